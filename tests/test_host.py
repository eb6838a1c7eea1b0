"""The XLA options jaxgrid sets on import: checked against jaxlib, off on request."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from jaxgrid import host

ROOT = Path(__file__).resolve().parents[1]


def _flags_after_import(**env: str) -> str:
    """``XLA_FLAGS`` in a fresh process after ``import jaxgrid`` with ``env`` set."""
    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    environ.update(env)
    done = subprocess.run(
        [sys.executable, "-c", "import os, jaxgrid; print(os.environ.get('XLA_FLAGS', ''))"],
        cwd=ROOT, env=environ, capture_output=True, text=True, check=True, timeout=600)
    return done.stdout.strip()


def test_every_option_is_known_to_the_installed_jaxlib():
    names = {n for o in host.XLA_OPTIONS for n in o.names}
    assert host.known_option_names(names) == names
    isa = set(host.cpu_info().isa) if host.cpu_info().vector_bits >= 512 else set()
    assert host.tuning_options() == [o for o in host.XLA_OPTIONS if not o.isa or o.isa in isa]


def test_an_option_needing_a_cpu_feature_is_set_only_where_the_cpu_has_it(monkeypatch):
    wide = next(o for o in host.XLA_OPTIONS if o.isa == "avx512f")
    monkeypatch.setattr(host, "_CPU", [host.CpuInfo("with AVX-512", ("avx2", "avx512f"), {})])
    assert wide in host.tuning_options()
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_max_isa=AVX2")  # limited to AVX2: not set
    assert host.cpu_info().vector_bits == 256 and wide not in host.tuning_options()
    monkeypatch.setattr(host, "_CPU", [host.CpuInfo("AVX2 only", ("avx2",), {})])
    monkeypatch.delenv("XLA_FLAGS")
    assert wide not in host.tuning_options()


def test_an_unknown_option_name_is_never_set(monkeypatch):
    bogus = host.XlaOption("--xla_cpu_no_such_option=1", ("xla_cpu_no_such_option",),
                                (0, 1), "a name jaxlib does not have")
    assert host.known_option_names({"xla_cpu_no_such_option"}) == set()
    monkeypatch.setattr(host, "XLA_OPTIONS", (*host.XLA_OPTIONS, bogus))
    assert bogus not in host.tuning_options()
    too_new = host.XlaOption(host.XLA_OPTIONS[0].flag, host.XLA_OPTIONS[0].names,
                                  (99, 0), "measured on a jaxlib that does not exist yet")
    monkeypatch.setattr(host, "XLA_OPTIONS", (too_new,))
    assert host.tuning_options() == []


def test_import_sets_the_options_and_tuning_zero_sets_none():
    tuned = _flags_after_import(JAXGRID_CPU_DEVICES="2")
    for option in host.XLA_OPTIONS:
        assert (option.flag in tuned) == (option in host.tuning_options()), option.flag
    assert "--xla_force_host_platform_device_count=2" in tuned
    plain = _flags_after_import(JAXGRID_CPU_DEVICES="2", JAXGRID_XLA_TUNING="0")
    assert plain == "--xla_force_host_platform_device_count=2"
    assert _flags_after_import(JAXGRID_CPU_DEVICES="0") == ""


def test_user_flags_win():
    mine = "--xla_cpu_use_fusion_emitters=true --xla_backend_extra_options=foo=1"
    flags = _flags_after_import(JAXGRID_CPU_DEVICES="2", XLA_FLAGS=mine)
    assert flags.count("xla_cpu_use_fusion_emitters") == 1 and mine in flags
    assert flags.count("--xla_backend_extra_options") == 1


def test_the_users_own_flags_are_kept_apart_from_jaxgrids():
    """What a child process limited otherwise (the benchmark's AVX2 pass) starts from."""
    code = ("import os, jaxgrid; "
            "print(jaxgrid.host.user_xla_flags() + '|' + os.environ['XLA_FLAGS'])")
    environ = dict(os.environ, JAXGRID_CPU_DEVICES="2", XLA_FLAGS="--xla_dump_to=/nowhere")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=environ,
                          capture_output=True, text=True, check=True, timeout=600)
    user, full = done.stdout.strip().split("|")
    assert user == "--xla_dump_to=/nowhere"
    assert full.startswith(user) and "--xla_force_host_platform_device_count=2" in full
