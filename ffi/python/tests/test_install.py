"""The package as installed: the bundled library is the one loaded, its name follows the
platform, and TURNCOAT_LIB overrides it."""

import importlib.machinery
import os
from pathlib import Path

import pytest

import turncoat
from turncoat import _native

SOURCE_PACKAGE = Path(__file__).resolve().parents[1] / "turncoat"
# Set by run_tests.sh, which tests the package that `pip install ./ffi/python` installed.
INSTALLED = os.environ.get("TURNCOAT_EXPECT_INSTALLED") == "1"


@pytest.mark.skipif(not INSTALLED, reason="run_tests.sh tests the installed package")
def test_the_installed_package_and_its_bundled_library_are_used():
    package = Path(turncoat.__file__).resolve().parent
    assert package != SOURCE_PACKAGE and "site-packages" in package.parts
    loaded = Path(_native.lib()._name)
    assert loaded.parent == package
    assert loaded.name in {"libturncoat" + s for s in importlib.machinery.EXTENSION_SUFFIXES}
    # Exactly one copy: a stale one from an old build/ folder could be loaded instead.
    assert [p.name for p in package.glob("*turncoat*.*") if p.suffix != ".py"] == [loaded.name]
    assert turncoat.version()  # a call through it works


def test_library_names_follow_cargo_on_each_platform():
    assert _native.library_name("linux") == "libturncoat.so"
    assert _native.library_name("darwin") == "libturncoat.dylib"
    assert _native.library_name("win32") == "turncoat.dll"
    assert _native.library_name("freebsd14") == "libturncoat.so"


def test_turncoat_lib_overrides_and_a_wrong_one_is_named(monkeypatch, tmp_path):
    real = Path(_native.lib()._name)
    monkeypatch.setenv("TURNCOAT_LIB", str(real))
    assert _native._candidates() == [real]
    assert _native.load_library().turncoat_version() == _native.lib().turncoat_version()
    missing = tmp_path / "nowhere.so"
    monkeypatch.setenv("TURNCOAT_LIB", str(missing))
    with pytest.raises(OSError, match="TURNCOAT_LIB names no file") as caught:
        _native.load_library()
    assert str(missing) in str(caught.value)


def test_no_library_anywhere_says_how_to_get_one(monkeypatch, tmp_path):
    monkeypatch.delenv("TURNCOAT_LIB", raising=False)
    monkeypatch.delenv("CARGO_TARGET_DIR", raising=False)
    fake = tmp_path / "a" / "b" / "turncoat" / "_native.py"
    monkeypatch.setattr(_native, "__file__", str(fake))
    with pytest.raises(OSError, match=r"pip install \./ffi/python") as caught:
        _native.load_library()
    assert str(fake.parent / _native.LIBRARY_NAME) in str(caught.value)
