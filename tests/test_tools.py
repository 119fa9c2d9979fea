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
