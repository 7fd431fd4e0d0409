"""OpenSim 4.6's Scale and IK tools on a trial of the OpenCap lab-validation subject, with
OpenCap's set-up files: the peer of `drakecap ik`.

    python benchmarks/opensim_ik.py DATA TRIAL WORK

Run as a command, it is OpenSim's whole command, as `drakecap ik --static` is ours: opensim's
import, Scale on static1, IK on the trial and the files written; it imports nothing else, and
prints the frames and the IK tool's own wall time (s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

MASS = 60.0


def run_opensim(data: Path, trial: str, work: Path):
    """OpenSim 4.6 Scale (static1, unless `work` holds its model already) and IK with
    OpenCap's set-up files. -> (motion path, IK wall time s, frames, the marker errors' .sto),
    or None without opensim."""
    try:
        import opensim as osim
    except ImportError:
        return None
    osim.Logger.setLevelString("error")
    models, markers = data / "models", data / "mocap/labvalidation_subject4/MarkerData"
    scaled = work / "opensim_scaled.osim"
    if not scaled.exists():
        static = osim.MarkerData(str(markers / "static1.trc"))
        t0, t1 = static.getStartFrameTime(), static.getLastFrameTime()
        tool = osim.ScaleTool(str(models / "Setup_scaling_LaiUhlrich2022_Mocap.xml"))
        tool.setPathToSubject("")       # our paths are absolute, not relative to the set-up
        # OpenCap's set-up has tasks for coordinates the model lacks (knee_adduction_r),
        # which OpenSim's assembler rejects: drop them, as drakecap's scaling does.
        generic = osim.Model(str(models / "LaiUhlrich2022.osim"))
        names = {generic.getCoordinateSet().get(i).getName()
                 for i in range(generic.getCoordinateSet().getSize())}
        tasks = tool.getMarkerPlacer().getIKTaskSet()
        for i in reversed(range(tasks.getSize())):
            task = tasks.get(i)
            if task.getConcreteClassName() == "IKCoordinateTask" and task.getName() not in names:
                tasks.remove(i)
        tool.setSubjectMass(MASS)
        tool.getGenericModelMaker().setModelFileName(str(models / "LaiUhlrich2022.osim"))
        tool.getGenericModelMaker().setMarkerSetFileName(str(models / "LaiUhlrich2022_markers_mocap.xml"))
        times = osim.ArrayDouble()
        times.append(t0)
        times.append(t1)
        for step in (tool.getModelScaler(), tool.getMarkerPlacer()):
            step.setMarkerFileName(str(markers / "static1.trc"))
            step.setTimeRange(times)
            step.setOutputModelFileName(str(scaled))
        tool.getModelScaler().setOutputModelFileName(str(work / "opensim_scaled_only.osim"))
        tool.run()
    ik = osim.InverseKinematicsTool(str(models / "Setup_IK_Mocap.xml"))
    ik.setName(f"opensim_{trial}")
    model = osim.Model(str(scaled))
    ik.setModel(model)
    trc = markers / f"{trial}.trc"
    data_trc = osim.MarkerData(str(trc))
    ik.setMarkerDataFileName(str(trc))
    ik.setStartTime(data_trc.getStartFrameTime())
    ik.setEndTime(data_trc.getLastFrameTime())
    motion = work / f"opensim_{trial}.mot"
    ik.setOutputMotionFileName(str(motion))
    ik.setResultsDir(str(work))
    start = time.perf_counter()
    ik.run()
    wall = time.perf_counter() - start
    return motion, wall, data_trc.getNumFrames(), work / f"opensim_{trial}_ik_marker_errors.sto"


if __name__ == "__main__":
    result = run_opensim(Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3]))
    if result is None:
        sys.exit("opensim is not installed")
    print(f"frames {result[2]} ik_wall_s {result[1]:.4f}")
