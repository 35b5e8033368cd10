import io

import numpy as np
import pytest

from cdpr_slice2traj.errors import OutputError
from cdpr_slice2traj.output.csvfile import CSV_DEFAULT, csv_header, resolve_columns, write_csv
from cdpr_slice2traj.types import SampleBlock

ALL_EXTRA = ("speed", "tension", "feature", "gcode_line", "motor")


def make_block(start, k, n_cables=3, seed=0, motors=True, scale=10.0):
    rng = np.random.default_rng(seed + start)
    idx = np.arange(start, start + k, dtype=np.int64)
    return SampleBlock(
        index=idx, t_s=idx / 1000.0,
        position_m=rng.uniform(-scale, scale, (k, 3)),
        length_m=rng.uniform(0, scale, (k, n_cables)),
        e_mm=rng.uniform(-scale, 100 * scale, k),
        feature=rng.integers(0, 3, k).astype(np.int8),
        gcode_line=rng.integers(0, 10**6, k),
        speed_mps=rng.uniform(0, 2, k),
        tension_n=rng.uniform(0, 100, (k, n_cables)),
        motor_counts=rng.integers(-2**40, 2**40, (k, n_cables)) if motors else None)


def render(blocks, **kw):
    buf = io.BytesIO()
    n = write_csv(buf, blocks, n_cables=kw.pop("n_cables", 3), **kw)
    return n, buf.getvalue()


def test_header_default_and_extras():
    assert csv_header(3) == "t_s,l1_m,l2_m,l3_m,x_m,y_m,z_m,e_mm\n"
    assert csv_header(4, ALL_EXTRA) == (
        "t_s,l1_m,l2_m,l3_m,l4_m,x_m,y_m,z_m,e_mm,speed_mps,t1_n,t2_n,t3_n,"
        "t4_n,feature,gcode_line,motor1_counts,motor2_counts,motor3_counts,motor4_counts\n")
    assert csv_header(3, ["gcode_line", "speed"]).endswith("e_mm,gcode_line,speed_mps\n")
    assert resolve_columns(CSV_DEFAULT + ("feature",)) == CSV_DEFAULT + ("feature",)


@pytest.mark.parametrize("cols, msg", [(["bogus"], "unknown CSV column 'bogus'"),
                                       (["speed", "speed"], "given twice")])
def test_bad_columns(cols, msg):
    with pytest.raises(OutputError, match=msg):
        csv_header(3, cols)


def test_rows_match_python_formatting():
    blocks = [make_block(0, 500), make_block(500, 301)]
    n, data = render(blocks, columns=ALL_EXTRA)
    assert n == 801
    lines = data.decode().split("\n")
    assert lines[0] == csv_header(3, ALL_EXTRA).strip() and lines[-1] == ""
    expect = []
    for b in blocks:
        for r in range(len(b)):
            vals = ([b.t_s[r]] + list(b.length_m[r]) + list(b.position_m[r]) + [b.e_mm[r],
                    b.speed_mps[r]] + list(b.tension_n[r]))
            row = [f"{v:.9f}" for v in vals] + [str(b.feature[r]), str(b.gcode_line[r])]
            expect.append(",".join(row + [str(c) for c in b.motor_counts[r]]))
    assert lines[1:-1] == expect


def test_float_motor_counts_get_decimals():
    b = make_block(0, 3)
    b = SampleBlock(**{**b.__dict__, "motor_counts": np.array([[1.5, -2.0, 3.25]] * 3)})
    _, data = render([b], columns=["motor"])
    assert data.decode().split("\n")[1].endswith(",1.500000000,-2.000000000,3.250000000")


def test_motor_column_needs_counts():
    with pytest.raises(OutputError, match="'motor' needs motor positions"):
        render([make_block(0, 10, motors=False)], columns=["motor"])


def test_deterministic_and_independent_of_blocking():
    one = render([make_block(0, 2000)], columns=ALL_EXTRA)[1]
    again = render([make_block(0, 2000)], columns=ALL_EXTRA)[1]
    b = make_block(0, 2000)
    split = [SampleBlock(**{k: (v[s] if isinstance(v, np.ndarray) else v)
                            for k, v in b.__dict__.items()})
             for s in (slice(0, 1), slice(1, 1234), slice(1234, 2000))]
    assert one == again == render(split, columns=ALL_EXTRA)[1]


def _format_one_column(values):
    k = len(values)
    z = np.zeros(k)
    b = SampleBlock(np.arange(k), values, np.zeros((k, 3)), np.zeros((k, 1)), z,
                    np.zeros(k, np.int8), np.zeros(k, np.int64), z, np.zeros((k, 1)))
    _, data = render([b], n_cables=1)
    return [line.split(",", 1)[0] for line in data.decode().split("\n")[1:-1]]


def test_formatter_agrees_with_python_on_a_million_values():
    rng = np.random.default_rng(7)
    n = 250_000
    bits = rng.integers(0, 2**63, 4 * n, dtype=np.int64).view(np.float64)
    vals = np.concatenate([
        rng.uniform(-1e4, 1e4, n),                                  # realistic magnitudes
        np.exp(rng.uniform(-30, np.log(9.1e9), n)) * rng.choice([-1, 1], n),
        rng.integers(-2**40, 2**40, n) / 1024.0,                    # exact decimal ties
        bits[np.abs(bits) < 9.2e9][:n],                             # any bit pattern in range
        np.array([0.0, -0.0, 5e-324, -5e-324, 5e-10, -5e-10, 1.5e-9, 2.5e-9, 9.19999e9,
                  2.0**52 / 1e9, 4503599.6273704965, 0.0009765625])])
    got = _format_one_column(vals)
    assert got == [f"{v:.9f}" for v in vals.tolist()]


def test_integers_including_extremes():
    b = make_block(0, 4)
    mc = np.array([[0, -1, 2**63 - 1], [-2**63, 10, -10], [7, 8, 9], [1, 2, 3]], np.int64)
    b = SampleBlock(**{**b.__dict__, "motor_counts": mc})
    _, data = render([b], columns=["motor"])
    tails = [",".join(line.split(",")[-3:]) for line in data.decode().split("\n")[1:-1]]
    assert tails == [",".join(str(v) for v in row) for row in mc.tolist()]


def test_reads_back_with_loadtxt(tmp_path):
    blocks = [make_block(0, 3000, scale=100.0), make_block(3000, 2000, scale=100.0)]
    _, data = render(blocks, columns=["speed", "tension"])
    back = np.loadtxt(io.BytesIO(data), delimiter=",", skiprows=1)
    x = np.concatenate([np.column_stack([b.t_s, b.length_m, b.position_m, b.e_mm, b.speed_mps,
                                         b.tension_n]) for b in blocks])
    err = np.abs(back - x).max()
    assert err <= 5e-10 + 2 * np.spacing(np.abs(x).max())


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e10])
def test_refuses_non_finite_and_huge(bad):
    b = make_block(0, 10)
    b.position_m[7, 1] = bad
    with pytest.raises(OutputError) as info:
        render([b])
    assert "y_m" in str(info.value) and "sample 7" in str(info.value)


def test_wrong_cable_count():
    with pytest.raises(OutputError, match="expected"):
        render([make_block(0, 10, n_cables=4)])


def test_a_refused_block_stops_the_writing_at_the_block_before():
    """Blocks are rendered and written in a thread while the next is made: a value the
    formatter refuses in the second block is raised, and the output ends with the first
    block's rows (the second and third are not written)."""
    blocks = [make_block(0, 10), make_block(10, 10), make_block(20, 10)]
    blocks[1].e_mm[3] = np.nan
    buf = io.BytesIO()
    with pytest.raises(OutputError, match="sample 13"):
        write_csv(buf, iter(blocks), n_cables=3)
    _, first = render(blocks[:1])
    assert buf.getvalue() == first


class _SlowThread(io.BytesIO):
    """An output whose writes from the writer's thread take 0.2 s; it keeps their sizes."""

    def __init__(self):
        super().__init__()
        self.sizes = []

    def write(self, data):
        import threading
        import time
        if threading.current_thread() is not threading.main_thread():
            time.sleep(0.2)
        self.sizes.append(len(data))
        return super().write(data)


def test_the_callers_error_waits_for_the_block_in_hand():
    """An error while the next block is made (a planning error) is the one raised, after
    the block being written is written whole: nothing writes to an output the caller then
    removes."""
    def blocks():
        yield make_block(0, 1000)
        raise RuntimeError("planning failed")

    out = _SlowThread()
    with pytest.raises(RuntimeError, match="planning failed"):
        write_csv(out, blocks(), n_cables=3)
    _, whole = render([make_block(0, 1000)])
    assert out.getvalue() == whole and len(out.sizes) == 2


def test_an_interrupted_wait_still_finishes_the_block_in_hand(monkeypatch):
    """Ctrl-C while the writer waits for the thread's block: the interrupt is raised once
    that block is written whole, so nothing writes to an output the CLI then removes."""
    import concurrent.futures
    real = concurrent.futures.Future.result

    def interrupted(self, timeout=None):
        monkeypatch.setattr(concurrent.futures.Future, "result", real)
        raise KeyboardInterrupt

    monkeypatch.setattr(concurrent.futures.Future, "result", interrupted)
    out = _SlowThread()
    with pytest.raises(KeyboardInterrupt):
        write_csv(out, iter([make_block(0, 100), make_block(100, 100)]), n_cables=3)
    _, first = render([make_block(0, 100)])
    assert out.getvalue() == first and len(out.sizes) == 2   # header, first block whole
