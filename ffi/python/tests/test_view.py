"""The episode player (``turncoat view``, ``turncoat.view_html``) in a real browser: Debian's
Chromium, headless, driven by Playwright (``executable_path``, no browser download).

The page is loaded from disk with the network off; it must make no request, hold one frame per
recorded step, show after any step exactly the kernel's positions and health (the CLI's
``--states`` JSON, computed by the kernel's plain step apart from the page's data), advance when
played, and draw the units where they stand.

Needs the ``turncoat`` binary (``$TURNCOAT_BIN``, else the cargo target's release build),
``playwright`` and ``/usr/bin/chromium``; run_tests.sh provides all three, and there a missing
one is a failure.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import time
import zlib
from pathlib import Path

import pytest

import turncoat

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM = "/usr/bin/chromium"
# The network of the test machine is closed: no first-run, sync, update or QUIC traffic.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REQUIRED = os.environ.get("TURNCOAT_EXPECT_INSTALLED") == "1"
# The page's ground colours (player.js): the walkable strip and the land outside it.
GROUND = {(0x25, 0x2B, 0x33), (0x0D, 0x0F, 0x12)}


def _missing(what: str):
    if REQUIRED:
        pytest.fail(f"{what} is missing (run_tests.sh installs it)")
    pytest.skip(f"{what} is missing")


@pytest.fixture(scope="module")
def binary() -> str:
    given = os.environ.get("TURNCOAT_BIN")
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    found = Path(given) if given else target / "release" / "turncoat"
    if not found.is_file():
        _missing(f"the turncoat binary ({found})")
    return str(found)


@pytest.fixture(scope="module")
def recorded(binary, tmp_path_factory) -> dict:
    """Two (8+3)m-vs-8m episodes, their page and the kernel's states at every step."""
    folder = tmp_path_factory.mktemp("view")
    replay = folder / "run.tcrp"
    subprocess.run(
        [binary, "play", "--map", "8m", "--traitors", "3", "--traitor-policy", "random",
         "--episodes", "2", "--seed", "7", "--record", str(replay)],
        check=True, capture_output=True,
    )
    states = folder / "states.json"
    page = folder / "run.html"
    html = turncoat.view_html(replay, all_episodes=True, states=states, binary=binary)
    page.write_text(html, encoding="utf-8")
    return {"folder": folder, "page": page, "states": json.loads(states.read_text())["episodes"]}


@pytest.fixture(scope="module")
def browser_page(recorded):
    """The page open in headless Chromium, offline, every request it makes recorded."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("playwright")
    if not Path(CHROMIUM).is_file():
        _missing(CHROMIUM)
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(recorded["folder"] / "profile"),
            executable_path=CHROMIUM,
            args=CHROMIUM_ARGS,
            headless=True,
            offline=True,
            viewport={"width": 1100, "height": 800},
        )
        requests: list[str] = []
        context.on("request", lambda request: requests.append(request.url))
        page = context.pages[0] if context.pages else context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        url = recorded["page"].as_uri()
        page.goto(url)
        _wait_for(page, "document.body.dataset.ready === '1'")
        yield {"page": page, "requests": requests, "errors": errors, "url": url}
        context.close()


def _wait_for(page, condition: str, seconds: float = 20.0):
    """Polls `condition` through the DevTools protocol (the page's policy forbids the
    eval that Playwright's own wait_for_function uses)."""
    deadline = time.monotonic() + seconds
    while not page.evaluate(condition):
        assert time.monotonic() < deadline, f"{condition} did not become true"
        time.sleep(0.05)


def test_the_page_makes_no_request(browser_page):
    # The only fetch is the file itself: scripts, styles and frames are inline.
    assert browser_page["requests"] == [browser_page["url"]]
    assert browser_page["errors"] == []


def test_one_frame_per_recorded_step(browser_page, recorded):
    page = browser_page["page"]
    assert page.evaluate("turncoatView.episodeCount") == len(recorded["states"]) == 2
    for index, episode in enumerate(recorded["states"]):
        page.evaluate(f"turncoatView.selectEpisode({index})")
        assert page.evaluate("turncoatView.frameCount") == episode["steps"]
        assert len(episode["states"]) == episode["steps"] + 1


def test_each_step_shows_the_kernels_units(browser_page, recorded):
    page = browser_page["page"]
    for index, episode in enumerate(recorded["states"]):
        page.evaluate(f"turncoatView.selectEpisode({index})")
        last = episode["steps"]
        for step in sorted({1, 2, last // 3, last // 2, last - 1, last}):
            assert page.evaluate(f"turncoatView.stepTo({step})") == step
            shown = page.evaluate(
                "turncoatView.units().map(u => [u.xBits, u.yBits, u.health, u.cooldown])"
            )
            assert shown == episode["states"][step], f"episode {index}, step {step}"
    # The last step has the dead as the kernel has them: some unit died in the battle.
    assert any(unit[2] == 0 for unit in recorded["states"][0]["states"][-1])


def test_play_advances_the_frames(browser_page):
    page = browser_page["page"]
    page.evaluate("turncoatView.selectEpisode(0); turncoatView.setSpeed(16); turncoatView.play()")
    _wait_for(page, "turncoatView.step >= 4")
    page.evaluate("turncoatView.pause()")
    assert page.evaluate("turncoatView.playing") is False
    # Keyboard: the right arrow steps forward, space plays.
    at = page.evaluate("turncoatView.step")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("turncoatView.step") == at + 1
    page.keyboard.press(" ")
    assert page.evaluate("turncoatView.playing") is True
    page.evaluate("turncoatView.pause()")


def test_the_screenshot_draws_the_units_where_they_stand(browser_page, recorded):
    page = browser_page["page"]
    page.evaluate("turncoatView.selectEpisode(0); turncoatView.stepTo(5)")
    page.mouse.move(0, 0)
    shot = recorded["folder"] / "page.png"
    page.screenshot(path=str(shot))
    _, _, pixels = _decode_png(shot.read_bytes())
    # The canvas's drawing area in the page (inside its border), at one pixel per CSS pixel.
    left, top, width = page.evaluate(
        "(() => { const m = document.getElementById('map'), b = m.getBoundingClientRect();"
        " return [b.left + m.clientLeft, b.top + m.clientTop, m.clientWidth]; })()"
    )
    assert width == 640
    units = page.evaluate("turncoatView.units()")
    points = page.evaluate("turncoatView.units().map(u => turncoatView.canvasPoint(u.index))")
    alive = [point for unit, point in zip(units, points) if unit["alive"]]
    assert len(alive) >= 10
    for x, y in alive:
        pixel = pixels[round(top + y)][round(left + x)]
        assert pixel not in GROUND, f"nothing drawn at ({x:.0f}, {y:.0f}): {pixel}"
    # The check can fail: a corner of the map, far from every unit, is ground.
    assert pixels[round(top + 5)][round(left + 5)] in GROUND


def test_view_html_reports_a_refused_replay(binary, tmp_path):
    broken = tmp_path / "broken.tcrp"
    broken.write_bytes(b"TCRP\x01\x08")
    with pytest.raises(turncoat.ViewError, match="truncated"):
        turncoat.view_html(broken, binary=binary)
    with pytest.raises(FileNotFoundError, match="TURNCOAT_BIN"):
        turncoat.view_html(broken, binary=tmp_path / "no-such-binary")


def _decode_png(data: bytes) -> tuple[int, int, list[list[tuple[int, int, int]]]]:
    """Rows of RGB pixels of an 8-bit RGB or RGBA, non-interlaced PNG (what Chromium writes)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    at, chunks, header = 8, [], None
    while at < len(data):
        (length,), kind = struct.unpack(">I", data[at : at + 4]), data[at + 4 : at + 8]
        body = data[at + 8 : at + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            chunks.append(body)
        at += 12 + length
    width, height, depth, colour, _, _, interlace = header
    assert depth == 8 and colour in (2, 6) and interlace == 0, header
    channels = 3 if colour == 2 else 4
    raw = zlib.decompress(b"".join(chunks))
    stride = width * channels
    rows, previous = [], bytearray(stride)
    for y in range(height):
        kind, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        for i in range(stride):
            left = line[i - channels] if i >= channels else 0
            up, corner = previous[i], previous[i - channels] if i >= channels else 0
            if kind == 1:
                line[i] = (line[i] + left) & 255
            elif kind == 2:
                line[i] = (line[i] + up) & 255
            elif kind == 3:
                line[i] = (line[i] + (left + up) // 2) & 255
            elif kind == 4:
                p = left + up - corner
                pa, pb, pc = abs(p - left), abs(p - up), abs(p - corner)
                line[i] = (line[i] + (left if pa <= pb and pa <= pc else up if pb <= pc else corner)) & 255
        rows.append([tuple(line[x * channels : x * channels + 3]) for x in range(width)])
        previous = line
    return width, height, rows
