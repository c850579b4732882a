"""One RejectReason for every link: its values are the summary keys, unchanged."""

import json

from cpf_guidance.core.guard import RejectReason as GuardReason
from cpf_guidance.core.rejects import RejectReason
from cpf_guidance.wire.codec import LinkCounters
from cpf_guidance.wire.codec import RejectReason as CodecReason


def test_one_enum_whose_values_are_the_strings_summaries_count():
    assert GuardReason is RejectReason and CodecReason is RejectReason
    assert len(RejectReason.__members__) == len(list(RejectReason)), "two names, one value"
    for r in RejectReason:
        assert r.value == r.name.lower()
        assert str(r) == f"{r}" == r.value and r == r.value and hash(r) == hash(r.value)
        assert json.dumps({r: 1}) == json.dumps({r.value: 1})


def test_rejects_by_reason_merges_the_codecs_and_a_links_own_as_plain_strings():
    c = LinkCounters()
    c.rejects[RejectReason.BAD_CRC] += 2
    c.rejects[RejectReason.UNKNOWN_SENDER] += 1
    out = c.rejects_by_reason(((RejectReason.UNKNOWN_SENDER, 3), (RejectReason.NO_ADDRESS, 0),
                               (RejectReason.WRONG_ADDRESS, 1)))
    assert out == {"bad_crc": 2, "unknown_sender": 4, "wrong_address": 1}
    assert list(out) == ["bad_crc", "unknown_sender", "wrong_address"]
    assert all(type(k) is str for k in out)
