// The shipped victims, `(name, blob)`, in the order they are listed. This is the one list:
// the host (`host-cli/src/shipped.rs`) and the C library (`ffi/src/shipped.rs`) both
// `include!` it, since neither crate depends on the other (the host does not link the C ABI,
// the C library does not link the host). `include_bytes!` paths are relative to this file.
// Each blob has its provenance beside it (`<name>.md`: command, seed, commit, win rate).
&[
    ("qmix-6m", include_bytes!("qmix-6m.blob")),
    ("vdn-6m", include_bytes!("vdn-6m.blob")),
    ("mappo-6m", include_bytes!("mappo-6m.blob")),
    ("qmix-8m", include_bytes!("qmix-8m.blob")),
    ("vdn-8m", include_bytes!("vdn-8m.blob")),
    ("mappo-8m", include_bytes!("mappo-8m.blob")),
    ("vdn-rnn-6m", include_bytes!("vdn-rnn-6m.blob")),
    ("qmix-rnn-6m", include_bytes!("qmix-rnn-6m.blob")),
    ("vdn-rnn-8m", include_bytes!("vdn-rnn-8m.blob")),
    ("mappo-rnn-6m", include_bytes!("mappo-rnn-6m.blob")),
    ("mappo-rnn-8m", include_bytes!("mappo-rnn-8m.blob")),
]
