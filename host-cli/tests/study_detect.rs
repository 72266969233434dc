//! `turncoat study` with `detect = D`: a detector that cannot be read is refused before
//! anything runs, naming its path; a tiny study of scripted traitors gets the detector's
//! columns in summary.csv and a Detector table in report.md, on the documented episodes, the
//! same bytes again from `--summarise-only` on any thread count; without `detect` the same
//! study writes the same columns without them, and adding `detect` to it later scores it
//! without running anything again.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use turncoat_host::detect::episodes::trace_episodes;
use turncoat_host::detect::formation::Formation;
use turncoat_host::detect::metrics::{DetectionReport, ScoredEpisode};
use turncoat_host::detect::Detector;
use turncoat_host::shipped::shipped_victim;
use turncoat_host::traitors::evaluation::TEST_SEED_BASE;
use turncoat_host::traitors::TraitorSetup;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Behaviour, Scenario};

fn turncoat(args: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_turncoat"));
    command.args(args);
    for (k, v) in envs {
        command.env(k, v);
    }
    command.output().expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study-detect-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two scripted methods, one seed, a few evaluation episodes: seconds.
fn spec(detect: &str) -> String {
    format!(
        "[study]\nname = 'scripted'\neval_every = 1000\neval_episodes = 4\n{detect}\n\
         [[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['stop', 'random']\nseeds = [1]\n"
    )
}

fn study(dir: &Path, spec_text: &str, out: &Path) -> Output {
    let path = dir.join(format!("spec-{}.toml", out.file_name().unwrap().to_str().unwrap()));
    std::fs::write(&path, spec_text).unwrap();
    turncoat(&["study", "--spec", path.to_str().unwrap(), "--out", out.to_str().unwrap()], &[])
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn an_unreadable_detector_is_refused_before_anything_runs() {
    let dir = scratch("refused");
    let out = dir.join("missing");
    let refused = study(&dir, &spec("detect = 'nowhere/detector.blob'"), &out);
    assert!(!refused.status.success());
    assert!(stderr(&refused).contains("nowhere/detector.blob"), "{}", stderr(&refused));
    assert!(!out.exists(), "the study folder was made");

    // Random bytes are not a detector; the folder form finds detector.blob inside.
    std::fs::create_dir_all(dir.join("noise")).unwrap();
    let noise: Vec<u8> = (0..333u32).map(|k| (k.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    std::fs::write(dir.join("noise/detector.blob"), noise).unwrap();
    let out = dir.join("bad");
    let refused = study(&dir, &spec("detect = '../noise'"), &out);
    assert!(!refused.status.success());
    let err = stderr(&refused);
    assert!(err.contains("noise/detector.blob") && err.contains("not a detector blob"), "{err}");
    assert!(!out.exists(), "the study folder was made");
}

/// The CSV's rows as column name -> value, per method.
fn rows(csv: &str) -> Vec<Vec<(String, String)>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines.map(|l| header.iter().map(|h| h.to_string()).zip(l.split(',').map(str::to_owned)).collect()).collect()
}

fn field<'a>(row: &'a [(String, String)], name: &str) -> &'a str {
    &row.iter().find(|(h, _)| h == name).unwrap_or_else(|| panic!("no column {name}")).1
}

#[test]
fn a_study_with_a_detector_scores_every_traitor_run_and_summarises_it_again_to_the_same_bytes() {
    let dir = scratch("scored");
    let out = dir.join("study");
    std::fs::create_dir_all(&out).unwrap();
    let trained = turncoat(
        &[
            "detect",
            "train",
            "--traitor-policy",
            "stop",
            "--episodes",
            "4",
            "--alone-episodes",
            "4",
            "--epochs",
            "2",
            "--hidden",
            "8",
            "--out",
            out.join("detector").to_str().unwrap(),
        ],
        &[],
    );
    assert!(trained.status.success(), "{}", stderr(&trained));
    let ran = study(&dir, &spec("detect = 'detector'\ndetect_episodes = 6"), &out);
    assert!(ran.status.success(), "{}", stderr(&ran));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let table = rows(&csv);
    assert_eq!(table.len(), 2, "{csv}");
    for row in &table {
        for column in ["auc_step_20_mean", "auc_end_mean", "traitors_detected_mean"] {
            let v: f64 = field(row, column).parse().unwrap();
            assert!((0.0..=1.0).contains(&v), "{column} = {v} in {csv}");
        }
        let delay = field(row, "median_delay_mean");
        assert!(delay == "NaN" || delay.parse::<f64>().unwrap() >= 0.0, "{csv}");
    }
    let stop = table.iter().find(|r| field(r, "method") == "stop").expect("a stop row");

    // The documented episodes: 6 from the test seeds on, the kernel's formation, against the
    // shipped victims; the stop traitors' AUC at step 20 and at the end are these.
    let detector = Detector::read(&out.join("detector")).unwrap();
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let victims = shipped_victim("qmix-6m").unwrap().to_vec();
    let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
    let setup = TraitorSetup::new(scenario, victims, None, TraitorRewardMode::MinusR, shaping).unwrap();
    let stop_policy = AgentPolicy::Scripted(Behaviour::Stop);
    let hidden = indicatif::ProgressBar::hidden();
    let traces = trace_episodes(&setup, &stop_policy, 6, TEST_SEED_BASE, Formation::Kernel, &hidden).unwrap();
    let scored: Vec<ScoredEpisode> = traces.iter().map(|t| ScoredEpisode::of(&detector, t)).collect();
    let expected = DetectionReport::of(&scored, detector.threshold);
    assert_eq!(field(stop, "auc_step_20_mean"), format!("{:.4}", expected.auc_step_20), "{csv}");
    assert_eq!(field(stop, "auc_end_mean"), format!("{:.4}", expected.auc_end), "{csv}");

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let section = &report[report.find("## Detector").expect("a Detector section")..];
    assert!(section.contains("watched 6 episodes"), "{section}");
    assert!(section.contains("| (6+2)m-vs-6m | qmix | stop | 1 | "), "{section}");
    assert!(section.contains("| (6+2)m-vs-6m | qmix | random | 1 | "), "{section}");

    // From the runs alone, on one thread and on the default pool: the same bytes.
    for threads in ["1", "2"] {
        std::fs::remove_file(out.join("summary.csv")).unwrap();
        let again = turncoat(
            &["study", "--resume", out.to_str().unwrap(), "--summarise-only"],
            &[("RAYON_NUM_THREADS", threads)],
        );
        assert!(again.status.success(), "{}", stderr(&again));
        assert_eq!(std::fs::read_to_string(out.join("summary.csv")).unwrap(), csv, "{threads} threads");
    }

    // Without `detect`, the same study has the same rows without the detector's columns.
    let plain = dir.join("plain");
    let ran = study(&dir, &spec(""), &plain);
    assert!(ran.status.success(), "{}", stderr(&ran));
    let plain_csv = std::fs::read_to_string(plain.join("summary.csv")).unwrap();
    let columns = turncoat_host::study::detection::CSV_COLUMNS.split(',').count();
    for (with, without) in csv.lines().zip(plain_csv.lines()) {
        let fields: Vec<&str> = with.split(',').collect();
        assert_eq!(fields[..fields.len() - columns].join(","), without);
    }
    assert_eq!(csv.lines().count(), plain_csv.lines().count());
    let plain_json = std::fs::read_to_string(plain.join("summary.json")).unwrap();
    assert!(!plain_json.contains("detect"), "{plain_json}");
    assert!(!std::fs::read_to_string(plain.join("report.md")).unwrap().contains("Detector"));

    // The same spec with `detect` added, on the finished study: nothing runs again, and the
    // summary is the scored study's.
    let markers = |dir: &Path| -> Vec<String> {
        let runs = ["traitors/6m-2/qmix/stop-s1", "traitors/6m-2/qmix/random-s1"];
        runs.iter().map(|r| std::fs::read_to_string(dir.join(r).join("done.json")).unwrap()).collect()
    };
    let before = markers(&plain);
    let ran = study(&dir, &spec("detect = '../study/detector'\ndetect_episodes = 6"), &plain);
    assert!(ran.status.success(), "{}", stderr(&ran));
    assert_eq!(markers(&plain), before, "a finished run ran again");
    assert_eq!(std::fs::read_to_string(plain.join("summary.csv")).unwrap(), csv);
}
