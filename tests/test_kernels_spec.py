"""The kernels' layouts are named once: the index constants follow the name lists, the packers
refuse a missing or unknown field, and the recorder's columns follow the signal table."""

from __future__ import annotations

import numpy as np
import pytest

from adaptarm import signals
from adaptarm.compiled import spec

GROUPS = {"SIG": "SIG_", "IPAR": "IP_", "FPAR": "FP_", "PPAR": "PP_", "BLK": "BLK_", "PW": "W_", "PM": "M_",
          "CUR": "CUR_", "REC": "REC_", "SCUR": "SC_"}


@pytest.mark.parametrize("names,prefix", GROUPS.items())
def test_index_constants_number_their_name_list(names, prefix):
    """Each group's constants are 0, 1, … in the order of its name list, one per name."""
    listed = getattr(spec, names)
    consts = sorted((v, k) for k, v in vars(spec).items()
                    if k.startswith(prefix) and isinstance(v, int) and k not in ("FP_LENGTHS", "PP_LENGTHS"))
    assert [v for v, _ in consts] == list(range(len(listed))), (names, consts)
    assert len(set(listed)) == len(listed)


def test_vectors_put_the_per_joint_arrays_after_their_scalars():
    assert spec.FP_LENGTHS == len(spec.FPAR) and spec.PP_LENGTHS == len(spec.PPAR)
    f = spec.pack_fpar([1.0, 2.0], [3.0, 4.0], **{k: float(i) for i, k in enumerate(spec.FPAR)})
    np.testing.assert_array_equal(f[spec.FP_LENGTHS:], [1.0, 2.0, 3.0, 4.0])
    assert f[spec.FP_AUG] == spec.FPAR.index("aug_bandwidth")


def test_packers_refuse_a_missing_or_unknown_field():
    fields = {k: 0 for k in spec.IPAR}
    assert spec.pack_ipar(**fields).dtype == np.int64
    with pytest.raises(KeyError, match="nw"):
        spec.pack_ipar(**{k: 0 for k in spec.IPAR if k != "nw"})
    with pytest.raises(KeyError, match="extra"):
        spec.pack_ipar(**fields, extra=1)


def test_recorder_columns_follow_the_signal_table_in_any_order():
    """The compiled recorder writes each REC signal at the column the table gives it: the set of
    REC names is the compiled columns' set, and the offsets are read from signals.columns."""
    n, m = 4, 3
    cols = signals.columns(n, m, compiled=True)
    assert set(spec.REC) == {k for k in cols if k != "_width"}
    col = spec.record_columns(cols)
    assert [int(c) for c in col] == [cols[name][0] for name in spec.REC]
