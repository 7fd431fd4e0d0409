import numpy as np
import pytest

from drakecap.errors import DrakecapError
from drakecap.io.c3d import read_c3d
from drakecap.io.opensim_files import (
    MarkerData, TimeSeries, read_storage, read_trc, write_storage, write_trc)
from helpers import needs_shared


def _markers():
    rng = np.random.default_rng(3)
    p = rng.uniform(-1, 2, (20, 4, 3))
    p[3, 1] = np.nan                     # a gap
    p[10:, 3] = np.nan                   # a marker lost for good
    return MarkerData(time=np.arange(20) / 60.0, names=["a", "b.c", "d_e", "f"], p_GM=p, rate=60.0)


@pytest.mark.parametrize("units", ["m", "mm"])
def test_trc_round_trip_keeps_values_units_and_gaps(tmp_path, units):
    markers = _markers()
    write_trc(tmp_path / "x.trc", markers, units=units)
    back = read_trc(tmp_path / "x.trc")
    assert back.names == markers.names and back.rate == 60.0
    np.testing.assert_allclose(back.time, markers.time, atol=1e-6)
    assert np.array_equal(np.isnan(back.p_GM), np.isnan(markers.p_GM))
    np.testing.assert_allclose(back.p_GM, markers.p_GM, atol=1e-6, equal_nan=True)


def test_times_rounded_to_the_millisecond_read_back_on_their_even_grid(tmp_path):
    """OpenSim's example walk writes 60 Hz as 0.017, 0.033, 0.05 s: read, they
    are the 1/60 s grid again; a column with a dropped frame stays as it is."""
    markers = _markers()
    write_trc(tmp_path / "x.trc", markers)
    text = (tmp_path / "x.trc").read_text().splitlines()
    rows = [line.split("\t") for line in text[6:]]
    for row in rows:
        row[1] = f"{float(row[1]):.3f}"
    (tmp_path / "rounded.trc").write_text("\n".join(text[:6] + ["\t".join(r) for r in rows]) + "\n")
    time = read_trc(tmp_path / "rounded.trc").time
    np.testing.assert_allclose(np.diff(time), 1 / 60.0, atol=1e-12)
    np.testing.assert_allclose(time, np.arange(20) / 60.0, atol=1e-4)
    dropped = np.delete(np.arange(21) / 60.0, 7)
    series = TimeSeries(time=np.round(dropped, 3), labels=["a"], values=np.zeros((20, 1)))
    write_storage(tmp_path / "dropped.mot", series)
    np.testing.assert_allclose(read_storage(tmp_path / "dropped.mot").time, np.round(dropped, 3), atol=1e-9)


def test_trc_header_errors_are_clear(tmp_path):
    path = tmp_path / "bad.trc"
    write_trc(path, _markers())
    text = path.read_text().replace("\tm\t", "\tfurlong\t")
    path.write_text(text)
    with pytest.raises(DrakecapError, match="unknown marker units"):
        read_trc(path)
    path.write_text("hello\n")
    with pytest.raises(DrakecapError, match="not a .trc"):
        read_trc(path)
    with pytest.raises(DrakecapError, match="no such file"):
        read_trc(tmp_path / "missing.trc")


def test_mot_round_trip_converts_rotations_to_degrees(tmp_path):
    values = np.column_stack([np.linspace(0, 1, 5), np.linspace(0.1, 0.2, 5)])
    series = TimeSeries(time=np.arange(5) * 0.01, labels=["knee_angle_r", "pelvis_tx"],
                        values=values, name="Coordinates")
    write_storage(tmp_path / "k.mot", series, rotational={"knee_angle_r"}, in_degrees=True)
    text = (tmp_path / "k.mot").read_text()
    assert "inDegrees=yes" in text and "57.29578" in text        # 1 rad written in degrees
    back = read_storage(tmp_path / "k.mot", rotational={"knee_angle_r"})
    np.testing.assert_allclose(back.values, values, rtol=1e-7)
    assert back.labels == series.labels and back.name == "Coordinates"


def test_storage_errors_are_clear(tmp_path):
    path = tmp_path / "bad.mot"
    path.write_text("name\nversion=1\nendheader\ntime\ta\n0\t1\t2\n")
    with pytest.raises(DrakecapError, match="rows do not match"):
        read_storage(path)
    path.write_text("no header here\n")
    with pytest.raises(DrakecapError, match="endheader"):
        read_storage(path)


def test_reads_shared_trc_in_metres_and_millimetres():
    static = read_trc(needs_shared("mocap/labvalidation_subject4/MarkerData/static1.trc"))
    assert static.rate == 100 and static.p_GM.shape == (517, 55, 3)
    c7 = static.p_GM[:, static.index("C7")]
    assert 1.3 < np.nanmean(c7[:, 1]) < 1.6                        # Y up, metres
    gait = read_trc(needs_shared("mocap/gait2354_subject01/subject01_walk1.trc"))
    assert gait.rate == 60 and gait.p_GM.shape[1] == 41
    assert 0.7 < np.nanmean(gait.p_GM[:, gait.index("R.ASIS"), 1]) < 1.2   # mm -> m


def test_reads_shared_mot_and_sto():
    ik = read_storage(needs_shared("mocap/labvalidation_subject4/IK/walking1_ik.mot"))
    assert len(ik.labels) == 33 and ik.values.shape == (131, 33)
    assert np.abs(ik.column("knee_angle_r")).max() < 2.0           # radians, inDegrees=no
    gait = read_storage(needs_shared("mocap/gait2354_subject01/subject01_walk1_ik.mot"),
                        rotational={"knee_angle_r"})
    assert np.abs(gait.column("knee_angle_r")).max() < 2.0         # degrees converted
    moments = read_storage(needs_shared("mocap/gait2354_subject01/ref_inverse_dynamics.sto"))
    assert "knee_angle_r_moment" in moments.labels and moments.time[0] == pytest.approx(0.4, abs=1e-3)
    grf = read_storage(needs_shared("mocap/labvalidation_subject4/ID/walking1_grf.mot"))
    assert grf.column("ground_force_1_vy").max() > 500


def test_reads_c3d_markers_and_force_plates():
    markers, plates = read_c3d(needs_shared("mocap/c3d/walking2.c3d"))
    assert markers.rate == 250 and len(markers.names) == 44
    assert 0.5 < np.nanmedian(markers.p_GM[:, :, 1]) < 1.5        # lab Z up -> Y up, metres
    assert len(plates) == 2 and plates[0].rate == 2000
    vertical = np.nanmax(plates[0].force[:, 1])
    assert 500 < vertical < 1500                                   # a person's weight, upward
    loaded = plates[0].force[:, 1] > 100
    cop_y = plates[0].p_GC[loaded, 1]
    assert np.all(np.abs(cop_y) < 0.05)                           # centre of pressure on the floor


def test_joint_moments_load_as_they_were_saved(generic, tmp_path):
    from drakecap.io.moments_file import Kinetics

    rng = np.random.default_rng(4)
    kinetics = Kinetics(generic, np.arange(5) / 100, rng.normal(0, 30, (5, len(generic.coordinates))))
    kinetics.save(tmp_path / "m.sto", generic.height)
    loaded = Kinetics.load(tmp_path / "m.sto", generic)
    np.testing.assert_allclose(loaded.forces, kinetics.forces, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(loaded.time, kinetics.time, atol=1e-6)
    (tmp_path / "other.sto").write_text((tmp_path / "m.sto").read_text().replace("knee_angle_r_moment", "x"))
    with pytest.raises(DrakecapError, match="knee_angle_r_moment"):
        Kinetics.load(tmp_path / "other.sto", generic)
