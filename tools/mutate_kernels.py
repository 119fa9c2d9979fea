"""Mutation testing of the compiled kernels (``src/adaptarm/compiled/``: chain_planar, law, linalg, loop).

mutmut 3 does not mutate decorated functions, and every kernel is ``@njit``, so this script does
for the kernels what mutmut does elsewhere: it applies one source mutation at a time — each a
change that a wrong port of an equation would make (a flipped sign, a dropped term, a swapped
index, an off-by-one) — runs the tests that pin the compiled path to the numpy reference, and
reports which mutants the suite kills. The mutants are applied to a copy of the repository in a
temporary folder (its ``src`` first on ``PYTHONPATH``), never to the working tree, and each compiles
into its own numba cache, so neither the sources nor the project's cache can be left mutated.

    python tools/mutate_kernels.py            # all mutants, prints a table, exit 1 if any survives
    python tools/mutate_kernels.py --list     # the mutants only
    python tools/mutate_kernels.py --only null   # the mutants whose name contains "null"

Takes about a minute per mutant on a 2-core machine (the kernels recompile each time).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPILED = ROOT / "src" / "adaptarm" / "compiled"
#: the modules that hold kernels (kernels.py only re-exports them)
KERNEL_FILES = [COMPILED / f"{m}.py" for m in ("chain_planar", "chain_spatial", "law", "linalg", "loop", "loop_sampled")]
TESTS = ["tests/test_compiled.py", "tests/test_reference_run.py", "tests/test_study.py", "tests/test_realtime.py",
         "tests/test_redundant.py", "tests/test_arena.py", "tests/test_lean_mujoco.py", "tests/test_lean_own.py",
         "tests/test_chain_spatial.py", "tests/test_references.py", "tests/test_composite_compiled.py",
         "tests/test_mjcf_chain.py"]

# (name, text in the kernel modules, replacement): each text must occur exactly once among them all
MUTANTS = [
    ("ks sign branch flipped", "s += ks * (1.0 if ri > 0 else (-1.0 if ri < 0 else 0.0))",
     "s -= ks * (1.0 if ri > 0 else (-1.0 if ri < 0 else 0.0))"),
    ("ks sat branch flipped", "s += ks * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))",
     "s -= ks * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))"),
    ("ks tanh branch flipped", "s += ks * math.tanh(ri / phi_bl)", "s -= ks * math.tanh(ri / phi_bl)"),
    ("C network fed [q; 0]", "        sig[SIG_Z, n + i] = qd[i]", "        sig[SIG_Z, n + i] = 0.0 * qd[i]"),
    ("e = x - x_d (5.1 sign)", "sig[SIG_E, i] = xd[i] - sig[SIG_X, i]  # (5.1)",
     "sig[SIG_E, i] = sig[SIG_X, i] - xd[i]  # (5.1)"),
    ("r = ẋ - ẋ_r (5.3 sign)", "sig[SIG_R, i] = s1 - sig[SIG_XDOT, i]  # (5.3)",
     "sig[SIG_R, i] = sig[SIG_XDOT, i] - s1  # (5.3)"),
    ("adaptation law sign (5.6–5.8)", "dw[ud + lo + t] = gain[0, lo + t] * (at * f)",
     "dw[ud + lo + t] = -gain[0, lo + t] * (at * f)"),
    ("adaptation law sign, one gain per block (5.6–5.8)", "dw[ud + lo + t] = g * (at * f)",
     "dw[ud + lo + t] = -g * (at * f)"),
    ("adaptation of collapsed nodes sign", "dw[ud + lo + t] = gain[0, lo + t] * bf",
     "dw[ud + lo + t] = -gain[0, lo + t] * bf"),
    ("D row uses ẋ_r instead of ẍ_r", "return SIG_XRDD if kind == 0 else (SIG_XRD if kind == 1 else SIG_ONE)",
     "return SIG_XRD if kind == 0 else (SIG_XRD if kind == 1 else SIG_ONE)"),
    ("Gaussian width doubled", "a[u] *= -isig[u]", "a[u] *= -2.0 * isig[u]"),
    ("fused real-time update: σ/e-modification with the wrong sign", "c1 = 1.0 - leak * g if adapt else 1.0",
     "c1 = 1.0 + leak * g if adapt else 1.0"),
    ("compiled MuJoCo loop: applied torque without the actuator's gear", "tau[i] = mj.afrc[idx[2, i]] * act[3, i]",
     "tau[i] = mj.afrc[idx[2, i]]"),
    ("compiled MuJoCo loop: the weights never advance", "cur[SC_PARITY] = 1 - p  # the period done",
     "cur[SC_PARITY] = p  # the period done"),
    ("own plant's compiled loop: the weights never advance", "cur[SC_PARITY] = 1 - p  # the own plant's",
     "cur[SC_PARITY] = p  # the own plant's"),
    ("own plant's RK4: the third stage weighted 1, not 2", "k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]",
     "k1[i] + 2.0 * k2[i] + k3[i] + k4[i]"),
    ("Coriolis matrix: M + Mᵀ for M − Mᵀ", "C[a, b] = 0.5 * (Dd[a, b] + M[a, b] - M[b, a])",
     "C[a, b] = 0.5 * (Dd[a, b] + M[a, b] + M[b, a])"),
    ("fused real-time update: every call taken as in place", "inplace = w_in.ctypes.data == w_out.ctypes.data",
     "inplace = True"),
    ("bias node dropped", "            s += w[uw + lo + ng]\n", "            s += 0.0 * w[uw + lo + ng]\n"),
    ("forward Euler step halved", "        w_out[i] = w_in[i] + dt * dw[i]", "        w_out[i] = w_in[i] + 0.5 * dt * dw[i]"),
    ("RK4 weights 1-2-2-1 → 1-1-1-1",
     "v = y[jj] + (hh / 6.0) * (k1[jj] + 2.0 * k2[jj] + 2.0 * k3[jj] + k4[jj])",
     "v = y[jj] + (hh / 4.0) * (k1[jj] + k2[jj] + k3[jj] + k4[jj])"),
    ("gravity of the chain's links reversed", "G[k] = g * w[k] * phi[k]", "G[k] = -g * w[k] * phi[k]"),
    ("condition number: no rotation", "                rotated = True\n", "                rotated = False\n                continue\n"),
    ("null-space term not projected (N^T dropped)", "            s -= J[i, jj] * sig[SIG_NSC, i]",
     "            s -= 0.0 * J[i, jj] * sig[SIG_NSC, i]"),
    ("piecewise-polynomial reference: ẍ_d's falling factorial off by one",
     "a = (order - 1) * (order - 2) * coef[lo, 0, j]", "a = (order - 1) * (order - 1) * coef[lo, 0, j]"),
    ("sines reference: ẋ_d without its ω", "vd[i] += amp * w * c", "vd[i] += amp * c"),
    ("redundant analysis: J̄ = D⁻¹Jᵀ(JD⁻¹Jᵀ) (Λ⁻¹ for Λ)", "    matmul(Y, Lam, pm[M_JI, :n, :m], False)",
     "    matmul(Y, A, pm[M_JI, :n, :m], False)"),
    ("composite learning: the prediction-error term's sign", "dw[ud + i] += gain[0, i] * (phi * ek)",
     "dw[ud + i] -= gain[0, i] * (phi * ek)"),
    ("composite learning: the Gaussian's rate without its factor 2", "rate = -2.0 * b * s * isig[u]",
     "rate = -1.0 * b * s * isig[u]"),
    ("composite memory form: Θ̇_k without its forgetting", "dw[row_d + b] = phi1 * dw[ns + b] - lm * th",
     "dw[row_d + b] = phi1 * dw[ns + b]"),
    ("learned Coriolis force error against C_x ẋ, not (Ĉ_x − C_x)ẋ", "ev += (H[1, i, jj] - Cx[i, jj]) * rec[s, xd0 + jj]",
     "ev += Cx[i, jj] * rec[s, xd0 + jj]"),
    ("spatial chain: the joints' armature left out of D", "        D[a, a] += ch.arm[a]\n", "        D[a, a] += 0.0\n"),
    ("compiled MuJoCo loop: a float32 action not rounded", "mj.ctrl[a] = float(np.float32(u)) if act[4, i] != 0.0 else u",
     "mj.ctrl[a] = u"),
]


def occurrences(text: str) -> dict:
    """``{file: count}`` of ``text`` in every kernel module."""
    return {f: f.read_text().count(text) for f in KERNEL_FILES}


def home(text: str):
    """The one kernel module holding ``text`` once, or None when it is not exactly once among them all."""
    found = {f: c for f, c in occurrences(text).items() if c}
    return next(iter(found)) if len(found) == 1 and sum(found.values()) == 1 else None


def _copy_of_the_repository(dest: Path) -> Path:
    """The sources, tests, configs and examples copied to ``dest``: mutants are applied there, so
    the working tree is never changed (a killed run leaves nothing behind to be committed)."""
    import shutil

    for part in ("src", "tests", "configs", "examples", "tools"):
        shutil.copytree(ROOT / part, dest / part, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md", "mkdocs.yml"):
        if (ROOT / name).exists():
            shutil.copy2(ROOT / name, dest / name)
    return dest


def run(selected: list[tuple[str, str, str]]) -> int:
    for name, old, _ in selected:
        if home(old) is None:
            print(f"mutant {name!r}: its text occurs {sum(occurrences(old).values())} times in the kernels; fix the list")
            return 2
    rows = []
    with tempfile.TemporaryDirectory() as work:
        copy = _copy_of_the_repository(Path(work) / "repo")
        originals = {f: f.read_text() for f in KERNEL_FILES}
        for i, (name, old, new) in enumerate(selected, 1):
            f = home(old)
            for g, text in originals.items():  # the copy's module: one mutant at a time
                (copy / g.relative_to(ROOT)).write_text(text.replace(old, new) if g == f else text)
            with tempfile.TemporaryDirectory() as cache:
                env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(copy / "src")}
                r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *TESTS],
                                   cwd=copy, env=env, capture_output=True, text=True)
            killed = r.returncode != 0
            rows.append((name, killed))
            print(f"[{i}/{len(selected)}] {'killed  ' if killed else 'SURVIVED'}  {name}", flush=True)
    survived = [n for n, k in rows if not k]
    print(f"\n{len(rows) - len(survived)} killed, {len(survived)} survived of {len(rows)} kernel mutants")
    return 1 if survived else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--list", action="store_true", help="list the mutants and exit")
    p.add_argument("--only", default=None, metavar="TEXT", help="only the mutants whose name contains TEXT")
    args = p.parse_args()
    chosen = [m for m in MUTANTS if args.only is None or args.only in m[0]]
    if args.list:
        for name, old, new in chosen:
            print(f"- {name}: `{old.strip()}` → `{new.strip()}`")
        return 0
    if not chosen:
        print(f"no mutant's name contains {args.only!r}", file=sys.stderr)
        return 2
    return run(chosen)


if __name__ == "__main__":
    sys.exit(main())
