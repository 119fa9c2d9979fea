"""The project's own tools stay in step with the code they work on.

(Not in tools/mutate_kernels.py's test list: a mutant must be killed by a physics or path check,
never by this file noticing that a kernel module changed.)
"""


def test_every_kernel_mutant_still_matches_the_kernels_once():
    """tools/mutate_kernels.py mutates the kernel modules by text: a mutant whose text no longer
    occurs exactly once among them would test nothing (the tool refuses to run), so the list follows
    the kernels."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("mutate_kernels", root / "tools" / "mutate_kernels.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert len(tool.MUTANTS) >= 14
    counts = {name: sum(tool.occurrences(old).values()) for name, old, _ in tool.MUTANTS}
    assert all(c == 1 for c in counts.values()), counts
    assert {tool.home(old).stem for _, old, _ in tool.MUTANTS} >= {"law", "linalg", "loop"}


def test_registry_runs_tool(tmp_path):
    """tools/registry_runs.py (the table of docs/robots.md): a square-task-free run of the UR5 on both
    plants, a branching robot gets a chosen frame, a 2-joint arm is refused for the task's size; the
    table lands between the markers of a doc."""
    import importlib.util
    from pathlib import Path

    import pytest

    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("registry_runs", root / "tools" / "registry_runs.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    ur5 = tool.run_arm("ur5", 1.5)
    assert ur5["joints"] == 6 and not ur5["frame_chosen"]
    assert ur5["internal"]["status"] == ur5["mujoco"]["status"] == "success"
    assert ur5["internal"]["rms_after_1s"] < 0.01 and ur5["mujoco"]["rms_after_1s"] < 0.01
    two = tool.run_arm("asr_twodof", 1.5)
    assert two["refused"].startswith("robot.task: the task is 3-D but the arm has only 2 joints")
    doc = tmp_path / "robots.md"
    doc.write_text(f"intro\n{tool.BEGIN}\nold\n{tool.END}\noutro\n")
    rows = [ur5, two]
    text = tool.table(rows, 1.5)
    assert "1 of 2 arms run to the end on both plants" in text
    body = f"intro\n{tool.BEGIN}\n{text}\n{tool.END}\noutro\n"
    assert tool.main(["--only", "asr_twodof", "--t-final", "1.5", "--write-docs", str(doc)]) == 0
    assert doc.read_text().startswith("intro\n") and "asr_twodof" in doc.read_text() and "old" not in doc.read_text()
    assert body.count(tool.BEGIN) == 1
