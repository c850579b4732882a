"""tools/fuzz_session.py against a live lockstep session: it completes, flies exactly as
without the fuzzer, and every hostile datagram is counted as rejected where it arrived.

Why the flight can be bit-identical although the fuzzer's datagrams arrive at any moment:
each is rejected before anything it carries reaches a decision (the codec, the signature
and replay checks, the coordination link's address and sender checks, the stand-in's
address pin), no rejected datagram consumes a draw of the fault streams or moves a signing
clock (``adopt_peer_time`` is off in lockstep), and no genuine datagram was lost to a full
receive buffer (the kernel's drop counters, read at the end, are zero). The assertions
check each of these, then the equality.
"""

from __future__ import annotations

import json
import subprocess
import sys

from sitl_helpers import FIG3, ROOT, start_fuzzer

from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess

# 750 frames: seconds of fuzzing at 800 datagrams/s on any machine (500 are asked for), and
# the formation settled (it does by 3.3 s)
SETS = ["coordination.mu_m=0.01", "session.duration_s=15", "guidance.rate_hz=50"]


def test_fuzzed_session_completes_flies_as_without_and_counts_every_reject(tmp_path):
    out = tmp_path / "run"
    ref, _ = run_inprocess(load_mission(FIG3, SETS), "unicycle", tmp_path / "ref", plots=False,
                           road="autopilot")
    fz = start_fuzzer(out, "--rate", "800", "--seed", "5")
    sitl = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                             str(out), "--no-plots", "--quiet",
                             *[x for kv in SETS for x in ("--set", kv)]], cwd=ROOT)
    try:
        assert fz.wait(120) == 0, fz.stderr.read()
        assert sitl.wait(120) == 0
    finally:
        for p in (sitl, fz):
            if p.poll() is None:
                p.kill()
                p.wait()
    s = json.loads((out / "summary.json").read_text())
    rep = json.loads((out / "fuzz.json").read_text())
    assert s["outcome"] == "completed"
    assert set(rep["by_kind"]) == {"random", "oversized", "truncated", "bad_crc",
                                   "forged_header", "wrong_dialect", "forged_unsigned",
                                   "forged_signed", "replayed", "stranger"}
    assert rep["sent"] > 500
    # nothing genuine was lost, nothing hostile got through
    assert s["session"]["kernel_drops"] == 0
    assert s["formation"] == ref["formation"] and s["formation"]["theta_spread_m"] < 0.05
    for name in ("timeseries.csv", "events.csv"):
        assert (out / name).read_bytes() == (tmp_path / "ref" / name).read_bytes()
    for a, r in zip(s["aircraft"], ref["aircraft"], strict=True):
        assert {k: v for k, v in a.items() if "rejected" not in k} == \
            {k: v for k, v in r.items() if "rejected" not in k}
        rej = a["rejected_by_reason"]
        assert all(k.startswith(("link_", "vehicle_")) for k in rej), rej  # on the wire
        for k in ("link_junk", "link_truncated", "link_bad_crc", "link_unknown_message",
                  "link_unsigned", "link_bad_signature", "link_replay", "vehicle_junk",
                  "vehicle_bad_crc", "vehicle_wrong_address", "vehicle_not_companion"):
            assert rej.get(k, 0) > 0, (a["id"], k, rej)
    for v in s["session"]["vehicle"].values():
        assert v["mode"] == "GUIDED" and v["mirrors"] == []
    # every datagram that arrived before the session stopped reading was rejected (a
    # datagram holds one rejected region, rarely two)
    total = s["totals"]["messages_rejected"]
    assert rep["sent"] - rep["sent_in_tail"] <= total <= 1.05 * rep["sent"], (total, rep)
    for port, kinds in rep["by_port"].items():
        role, aid = port.split("_")
        a = s["aircraft"][int(aid) - 1]["rejected_by_reason"]
        got = sum(n for k, n in a.items() if k.startswith("link_" if role == "coordination"
                                                          else "vehicle_"))
        assert got <= 1.05 * sum(kinds.values()) + 1, (port, got, kinds)
