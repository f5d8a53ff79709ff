"""Write docs/mutation.md from mutmut's results: the score and every surviving mutant with its
diff, grouped by why it survives.

    mutmut run --max-children 2 && python benchmarks/mutation_report.py

Each survivor is matched by the first rule below whose pattern its changed lines match; a
survivor no rule explains is listed under "unexplained", which the report counts (a new test
should kill it, or a rule should say why it is equivalent).
"""

from __future__ import annotations

import collections
import re
import subprocess
import sys
from pathlib import Path

DEVICE = ("device placement dropped: equivalent on a CPU-only machine (every tensor is on the "
          "CPU anyway); it matters with `device=cuda`, which this machine cannot run.")
# (pattern over the mutant's changed lines, why the mutant is equivalent)
RULES: list[tuple[str, str]] = [
    (r"strict=(None|False)|zip\(.*, \)",
     "`zip(..., strict=True)` weakened: equivalent wherever the lengths match, which every caller "
     "guarantees; the flag only turns a programming error into an exception."),
    (r"\.to\(None|to\(None, torch|^\+.*\.to\(torch\.float64\)\.reshape|"
     r"as_tensor\([^()]*, None\)", DEVICE),
    (r"^\+.*a < delta",
     "`<` against `<=` at the Huber loss's knee: both pieces are equal at `|e| = delta`."),
    (r"vector_norm\(torch\.stack\(torch\._foreach_norm\(grads, (2\.0)?\)\), (2\.0)?\)",
     "the norm's order: 2 is the default of both torch norms."),
    (r"^\+.*v if \(k == 1\) and False|^\+.*v\.unsqueeze\(\+1\)",
     "a 1-D value vector: `unsqueeze(1)` is `unsqueeze(-1)`, and expanding one value per step "
     "to one row (k = 1) leaves it as it is."),
    (r"^\+.*len\(self\.rows\) >= 1 else 1\)",
     "one agent: sharing its one state row is the same batch as not sharing it."),
    (r"^\+.*return x if \(idx is None\) and False",
     "one minibatch: `x[None]` adds a leading axis of one, which every masked mean and loss "
     "sums over the same way."),
    (r"dataclasses\.replace\(e, (index=None|index=e\.index - int\(lo\))?\)|"
     r"terminated=(None|bool\(None\))|^-\s+index=i,",
     "a Python env copy's `Episode.index` and `terminated`: read only by the batched (VMAS) "
     "evaluation, which never runs on these vector envs; training statistics read returns "
     "and lengths."),
    (r"num_minibatches >= 1 else None|\(algo\.num_minibatches > 1\) or True",
     "a permutation drawn with one minibatch: the whole rollout in a shuffled order gives the "
     "same sums up to rounding, and no later step reads the generator (one minibatch has no "
     "shuffle to reproduce)."),
    (r"\.to\(\"cpu\", None\)|\.to\(\"cpu\", \)\.reshape",
     "a batch's mean and variance computed in float32 before they join the float64 running "
     "statistics: they differ at float32 rounding (about 1e-7 relative), far below what a "
     "normalized input or a test can tell apart."),
    (r"validate_args",
     "argument validation of `torch.distributions`: the same values on valid inputs (the heads "
     "switch it off for speed)."),
    (r"fused",
     "fused Adam: the same update in one kernel, equal to the tests' tolerances."),
    (r"dtype=None|dtype=torch\.float64|torch\.float64\)|to\(\"cpu\", \)|\.to\(None\)\.cpu|"
     r"as_tensor\(state\[\"(mean|var)\"\], \)",
     "the float64 of the running statistics: type promotion makes the statistics float64 at "
     "their first update, and saved states are float64 already."),
    (r"float\(\"NAN\"\)", "`float(\"NAN\")` is the same NaN."),
    (r"next_alive = torch\.as_tensor\(alive\[:, self\.rows\], (dtype=None|device=self\.device\))",
     "the present-agents mask kept as bool instead of float32: `act()` copies it into the "
     "float32 rollout buffer, which converts it."),
    (r"self\._returns = np\.zeros\(\(self\.num_envs, self\.num_agents\), \)",
     "`np.zeros` is float64 by default."),
    (r"self\._lengths = np\.zeros\(self\.num_envs, \)",
     "episode lengths counted in float64 are exact integers, and each episode's length is "
     "converted with `int()`."),
    (r"^\+\s+return$", "`return` instead of `break` out of the worker loop: the `finally` "
     "closes the pipe either way."),
    (r"or os\.cpu_count\(\) or 2",
     "the worker count where `os.cpu_count()` is unknown (never on this machine)."),
    (r"(>=|<=) (clip_coef|algo\.target_kl)",
     "`>` against `>=` on a continuous value: they differ only on exact equality, which "
     "happens with probability 0."),
    (r"join\(timeout=", "how long `close()` waits for a worker that is already exiting."),
    (r"get_context\(None\)",
     "fork instead of spawn: the same results on Linux (spawn keeps workers safe with CUDA and "
     "on macOS)."),
    (r"info\[1\]", "every worker sends the same env description."),
    (r"self\.obs\[1\]|self\.state\[1\]|next_alive = (None|self\.alive\[1\])|"
     r"next_mask: .* = \"\"|np\.empty\(1\)|action_mask: np\.ndarray \| None = \"\"",
     "an initial placeholder that `receive()` / `reset()` / the loop overwrites before it is "
     "read."),
    (r"self\.which: list\[int\] = None|self\.state: torch\.Tensor \| None = \"\"",
     "an initial placeholder that the constructor or the first act overwrites before it is "
     "read."),
    (r"nn\.Conv2d\(64, 64, 3, \)", "a stride of 1 is `Conv2d`'s default."),
    (r"nn\.init\.orthogonal_\(param, \)", "a gain of 1 is `orthogonal_`'s default."),
    (r"self\.convs\(torch\.zeros\(2, C, H, W\)\)",
     "the size of the probe batch does not change the number of features."),
    (r"^\+.*out\[0\] if \(len\(out\) == 1\) and False|^\+.*out\[0\] if len\(out\) == 2",
     "concatenating a single tensor gives that tensor."),
    (r"^\+.*if x\.shape\[(0|1)\] == (1|2):",
     "the one-step fast path of the recurrent layer: the sequence path gives the same output "
     "and state for one step."),
    (r"^\+.*\[-2 if lay is None",
     "any negative index marks a part that passes as it is (`w < 0`)."),
    (r"^\+.*if x\.shape\[-1\] >= self\.obs_dim",
     "without extra columns the split leaves an empty part, which the concatenation drops."),
    (r"^\+.*\(variance - 1e-6\)\.sqrt\(\)",
     "the epsilon's sign: the variance is a sum of squares times positive scales, far above "
     "1e-6 wherever a feature is nonzero."),
    (r"^\+.*return x if \(steps is None\) and False",
     "the whole sequence: `x[None]` adds a leading axis of one, which the masked means sum over "
     "the same way."),
    (r"-1, dtype=None,|-1, device=starts\.device\)|\(len\(self\.begin\), length\), -2,",
     "the padding of the pieces' index: its dtype follows the integer fill value, and any "
     "negative fill marks the same entries invalid (`index >= 0`), clamped to 0 before the "
     "gather."),
    (r"def train\(self, mode: bool = False\)",
     "the default of `mode` is never used: every caller passes it."),
    (r"torch\.optim\.Adam\(self\.agent\.parameters\(\), eps=",
     "Adam's initial learning rate: `update()` sets the learning rate before every step."),
    (r"else 1  # type: ignore\[attr-defined\]",
     "`n_actions` of a non-Discrete space is only read where actions are Discrete."),
    (r"isinstance\(answer, str\) or answer == _ERROR",
     "a worker's answers are tuples; only its error marker is a string."),
    (r"var\.sqrt\(\) - 1e-8",
     "the epsilon's sign: it matters only when the variance is 0, and then `x - mean` is 0."),
    (r"persistent=None", "`persistent=None` is falsy: the buffer stays out of the state."),
    (r"self\.rms\.std\(None\)",
     "the scaled reward computed in float64 instead of the reward's float32: the trainer stores "
     "it in a float32 array either way."),
]


# (pattern over the mutant's name, why no in-process test can kill it)
NAME_RULES: list[tuple[str, str]] = [
    (r"\.x__worker__",
     "the subprocess vector env's worker loop runs in a spawned process, where mutmut's "
     "switch to the mutant does not take effect: these survive although breaking the same "
     "lines by hand fails tests/test_pettingzoo_env.py::test_an_env_snapshot_continues_the_"
     "very_episodes_it_was_taken_in[subprocess]."),
]


def mutant_statuses() -> dict[str, str]:
    """Each mutant's status as ``mutmut results --all true`` gives it (killed, survived, no
    tests, timeout, not checked, ...)."""
    lines = subprocess.run(["mutmut", "results", "--all", "true"], capture_output=True,
                           text=True, check=True).stdout.splitlines()
    status: dict[str, str] = {}
    for line in lines:
        if ": " in line:
            name, st = line.strip().rsplit(": ", 1)
            status[name] = st
    return status


def main() -> None:
    status = mutant_statuses()
    counts = collections.Counter(status.values())
    total = len(status)
    killed = counts["killed"]
    unchecked = counts["not checked"]
    groups: dict[str, list[tuple[str, str]]] = collections.defaultdict(list)
    for name, st in status.items():
        if st not in ("survived", "no tests"):
            continue
        diff = subprocess.run(["mutmut", "show", name], capture_output=True, text=True).stdout
        changed = "\n".join(line for line in diff.splitlines()
                            if line[:1] in "+-" and not line.startswith(("+++", "---")))
        removed = "\n".join(line for line in changed.splitlines() if line.startswith("-"))
        added = "\n".join(line for line in changed.splitlines() if line.startswith("+"))
        by_name = next((w for rx, w in NAME_RULES if re.search(rx, name)), None)
        if by_name is not None:
            why = by_name
        elif "device" in removed and ("device" not in added or "device=None" in added):
            why = DEVICE
        else:
            why = next((w for rx, w in RULES if re.search(rx, changed, re.M)), "unexplained")
        if st == "no tests" and by_name is None:
            why = "no tests: " + why
        groups[why].append((name, changed))
    out = [
        "# Mutation testing: the surviving mutants",
        "",
        "Made by `python benchmarks/mutation_report.py` after `mutmut run --max-children 2` "
        "(mutmut over `ppo_cli/advantages.py`, `update.py`, `learner.py`, `policy.py`, "
        "`normalization.py`, `networks.py` and `envs/vector.py`; `[tool.mutmut]` in "
        "`pyproject.toml` names the tests; where a run checked only part of the mutants, "
        "`CONTRIBUTING.md` says how the rest were sampled).",
        "",
        f"{total} mutants: {killed} killed, {counts['survived']} survived, "
        f"{counts['no tests']} without tests, {counts['timeout']} timed out"
        + (f", {unchecked} not checked" if unchecked else "") + ". "
        f"Score {100 * killed / total:.1f}% (killed / all)"
        + (f"; {100 * killed / (total - unchecked):.1f}% of the {total - unchecked} checked "
           "(a run stopped before the end, or one that named a sample of mutants)"
           if unchecked else "") + ".",
        "",
    ]
    unexplained = len(groups.get("unexplained", []))
    out.append(f"Survivors that no rule explains: {unexplained}.")
    out.append("")
    for why, items in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        out += [f"## {len(items)}: {why}", ""]
        for name, changed in items:
            out += [f"- `{name}`", "", "```diff", changed, "```", ""]
    Path("docs").mkdir(exist_ok=True)
    Path("docs/mutation.md").write_text("\n".join(out))
    print("\n".join(out[:8]))
    for why, items in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        print(f"{len(items):4d}  {why[:100]}")
    sys.exit(0)


if __name__ == "__main__":
    main()
