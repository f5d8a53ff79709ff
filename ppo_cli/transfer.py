"""Transfer: start a run from another run's weights (``init_from=<run dir or checkpoint>``).

The source may differ in env, algorithm, observation size and number of agents (the seed
paper moves PPO weights from MPE Simple, 4 observation features, into MAPPO on Simple
Spread, 18 features and a critic on the 54-feature global state). Per target group, from its
source group (same name, ``transfer.groups``, or the source's only group):

- the first layer of the actor: the columns of the target features named in
  ``transfer.obs_map`` get the source features' columns, its biases are copied, and every
  other column keeps the fresh initialisation; with no map the input widths must match;
- every later layer of the actor, its recurrent layer (``model.recurrent``) and its action
  head: copied where the shapes match, else left fresh (both listed in the report); with
  ``transfer.head=fresh`` the head keeps its initialisation (a near-uniform policy), and with
  ``transfer.head_share`` below 1 it starts between the source's and its initialisation; with
  ``transfer.layers=first`` only the first layers are copied (mapped), every later one of
  actor and critic keeps its initialisation;
- the critic likewise (``transfer.critic=copy``), its first layer through
  ``transfer.state_map`` (global critic) or ``obs_map`` (local critics), or left fresh
  (``transfer.critic=fresh``).

The optimizer, schedules, normalization statistics and value normalization start fresh.
Features are named by ``env.obs_features`` / ``env.state_features`` (``{name:
"start:stop"}``) of each run's config, or given as ``start:stop`` slices. What cannot be done
(no such run, a layer whose units differ, a feature that does not exist, a group without a
counterpart) is a :class:`ConfigError` naming it, before any env step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from ppo_cli import runs
from ppo_cli.config import TrainConfig
from ppo_cli.errors import ConfigError
from ppo_cli.learner import GroupLearner


def source_checkpoint(init_from: str, which: str) -> Path:
    if not init_from.strip():
        raise ConfigError("init_from='': give a run dir or a checkpoint file")
    path = Path(init_from).expanduser()
    if path.is_file():
        return path
    if not path.is_dir():
        raise ConfigError(f"init_from={init_from!r}: no such run dir or checkpoint file")
    if not runs.is_run(path):
        raise ConfigError(f"init_from={init_from!r}: not a ppo-train run dir")
    try:
        return runs.checkpoint_path(path, which)
    except ConfigError as e:
        raise ConfigError(f"init_from={init_from!r}: {e}") from None


def parse_slice(text: str, features: dict[str, str], width: int, where: str) -> slice:
    """A feature name of ``features`` or ``start:stop`` -> a slice within ``[0, width)``."""
    spec = features.get(text, text)
    start, sep, stop = str(spec).partition(":")
    try:
        if not sep:
            raise ValueError
        s = slice(int(start), int(stop))
    except ValueError:
        known = ", ".join(features) or "none named"
        raise ConfigError(f"{where}: {text!r} is neither a named feature ({known}) nor a "
                          "start:stop slice") from None
    if not 0 <= s.start < s.stop <= width:
        raise ConfigError(f"{where}: {text!r} = {s.start}:{s.stop} is outside the {width} "
                          "input features")
    return s


def _linear_keys(state: dict[str, torch.Tensor], prefix: str) -> list[str]:
    """The weight keys of the Linear layers under ``prefix``, in order."""
    return [k for k in state if k.startswith(prefix) and k.endswith(".weight")
            and state[k].dim() == 2]


def _encoded(state: dict[str, torch.Tensor], prefix: str) -> bool:
    """Whether the network under ``prefix`` reads its inputs through a CNN encoder."""
    return any(k.startswith(prefix) and state[k].dim() == 4 for k in state)


def _check_encoders(target: dict[str, torch.Tensor], source: dict[str, torch.Tensor],
                    prefix: str, group: str) -> str:
    """The first Linear layer's key under ``prefix``, where both networks read their inputs
    the same way (both through a CNN encoder, or neither); else one line."""
    first = _linear_keys(target, prefix)[0]
    kinds = [_encoded(net, prefix) for net in (target, source)]
    if kinds[0] != kinds[1] or first not in source:
        said = ["through a CNN encoder" if k else "with an MLP" for k in kinds]
        raise ConfigError(f"transfer: group {group!r} layer {first}: the source's network "
                          f"reads its inputs {said[1]}, this run's {said[0]}; transfer "
                          "between runs whose model.encoder is the same")
    return first


def copy_part(target: dict[str, torch.Tensor], source: dict[str, torch.Tensor],
              prefixes: Sequence[str], feature_map: list[tuple[slice, slice]] | None,
              group: str, report: dict[str, Any], later: bool = True,
              recurrent_first: bool = False) -> None:
    """Copy one network (the actor: ``actor_body.`` and ``head.``; or ``critic.``) into
    ``target`` in place; ``feature_map`` pairs target with source input columns of the first
    layer (None: the widths must match); ``later=False`` copies the first layer alone;
    ``recurrent_first``: the inputs go into the recurrent layer (``*_memory.``), whose input
    widths must then match."""
    first = _check_encoders(target, source, prefixes[0], group)
    if _encoded(target, prefixes[0]) and (feature_map is not None or not later):
        what = "the maps" if feature_map is not None else "transfer.layers=first"
        raise ConfigError(f"transfer: group {group!r}: {what} reach the first Linear layer, "
                          "which reads a CNN encoder's features here, not the observation's; "
                          "with a CNN, transfer between runs of the same observations with "
                          "transfer.layers=all")
    for key in (f"{p}rnn.weight_ih_l0" for p in prefixes if p.endswith("memory.")):
        if (recurrent_first and key in target and key in source
                and target[key].shape[1] != source[key].shape[1]):
            raise ConfigError(f"transfer: group {group!r} layer {key}: the source reads "
                              f"{source[key].shape[1]} input features, this run "
                              f"{target[key].shape[1]} (with model.recurrent_first the inputs "
                              "go into the recurrent layer, which no map reaches); transfer "
                              "between runs of the same inputs")
    tw, sw = target[first], source[first]
    if tw.shape[0] != sw.shape[0]:
        raise ConfigError(f"transfer: group {group!r} layer {first}: the source has "
                          f"{sw.shape[0]} units, this run {tw.shape[0]}; no map makes them fit")
    if feature_map is None:
        if tw.shape[1] != sw.shape[1]:
            key = "state_map" if prefixes[0] == "critic." else "obs_map"
            alt = " or transfer.critic=fresh" if key == "state_map" else ""
            raise ConfigError(f"transfer: group {group!r} layer {first}: the source reads "
                              f"{sw.shape[1]} input features, this run {tw.shape[1]}; give "
                              f"transfer.{key} (target feature: source feature){alt}")
        tw.copy_(sw)
        report["copied"].append(f"{group}/{first}")
    else:
        for t, s in feature_map:
            tw[:, t] = sw[:, s]
        report["mapped"][f"{group}/{first}"] = {f"{t.start}:{t.stop}": f"{s.start}:{s.stop}"
                                                for t, s in feature_map}
    bias = first.removesuffix("weight") + "bias"
    target[bias].copy_(source[bias])
    report["copied"].append(f"{group}/{bias}")
    for key, value in target.items():
        if key in (first, bias) or not key.startswith(tuple(prefixes)):
            continue
        if later and key in source and source[key].shape == value.shape:
            value.copy_(source[key])
            report["copied"].append(f"{group}/{key}")
        else:
            report["fresh"].append(f"{group}/{key}")


def _map(spec: dict[str, str], target_features: dict[str, str], target_width: int,
         source_features: dict[str, str], source_width: int, key: str
         ) -> list[tuple[slice, slice]]:
    pairs = []
    for t_name, s_name in spec.items():
        t = parse_slice(t_name, target_features, target_width, f"transfer.{key} (this run)")
        s = parse_slice(str(s_name), source_features, source_width,
                        f"transfer.{key} (source)")
        if t.stop - t.start != s.stop - s.start:
            raise ConfigError(f"transfer.{key}.{t_name}={s_name}: {t.stop - t.start} features "
                              f"here, {s.stop - s.start} in the source")
        pairs.append((t, s))
    return pairs


def _memory_first(cfg: TrainConfig) -> bool:
    """A recurrent layer reads the inputs (the flag means nothing without a recurrent layer:
    the cartpole_novel preset sets it)."""
    return cfg.model.recurrent is not None and cfg.model.recurrent_first


def _check_recurrent_first(cfg: TrainConfig, src_cfg: TrainConfig) -> None:
    """With ``model.recurrent_first``, a network's observations (the critic's, the state) go
    into its recurrent layer, and the first Linear layer reads that layer's outputs: the maps
    and ``transfer.layers=first``, which take the first Linear layer as the one that reads
    the inputs, would write into the wrong layer; and a source whose layers read other inputs
    has no layer to copy into the same place."""
    mine, theirs = _memory_first(cfg), _memory_first(src_cfg)
    if not (mine or theirs):
        return
    tr = cfg.transfer
    which = "this run" if mine else "the source"
    uses = [k for k, on in (("transfer.obs_map", tr.obs_map), ("transfer.state_map", tr.state_map),
                            ("transfer.layers=first", tr.layers == "first")) if on]
    if uses:
        raise ConfigError(f"{uses[0]}: not with model.recurrent_first=true in {which} (its "
                          "observations go into the recurrent layer, which the maps and "
                          "transfer.layers=first do not reach); transfer between runs of the "
                          "same inputs with transfer.layers=all, or use "
                          "model.recurrent_first=false")
    if mine != theirs:
        raise ConfigError(f"model.recurrent_first={str(mine).lower()}: the source was trained "
                          f"with model.recurrent_first={str(theirs).lower()}, so its layers "
                          "read other inputs than this run's; train both the same way")


def initializer(cfg: TrainConfig) -> Callable[[Sequence[GroupLearner]], dict[str, Any]]:
    """The seam :func:`ppo_cli.train.train` calls once its networks are built: loads the source
    (raising before any training where it cannot be used) and returns a function that copies
    its weights into the learners and returns what it copied."""
    assert cfg.init_from is not None
    tr = cfg.transfer
    path = source_checkpoint(cfg.init_from, tr.checkpoint)
    data = runs.load_checkpoint(path)
    src_cfg = runs.run_config(data)
    _check_recurrent_first(cfg, src_cfg)

    first_memory = _memory_first(cfg)  # the source's the same (_check_recurrent_first)

    def apply(learners: Sequence[GroupLearner]) -> dict[str, Any]:
        names = [g.group.name for g in learners]
        sources = list(data["groups"])
        for t, s in tr.groups.items():
            if t not in names:
                raise ConfigError(f"transfer.groups.{t}: no group {t!r} in this run (groups: "
                                  f"{', '.join(names)})")
            if s not in sources:
                raise ConfigError(f"transfer.groups.{t}={s}: the source has no group {s!r} "
                                  f"(groups: {', '.join(sources)})")
        report: dict[str, Any] = {"checkpoint": str(path.resolve()),
                                  "source_env": src_cfg.env.id, "source_algo": src_cfg.algo.name,
                                  "groups": {}, "copied": [], "mapped": {}, "fresh": [],
                                  "mixed": {}}
        for learner in learners:
            name = learner.group.name
            src = tr.groups.get(name) or (name if name in sources else
                                          sources[0] if len(sources) == 1 else None)
            if src is None:
                raise ConfigError(f"transfer: group {name!r} has no counterpart in the source "
                                  f"(groups: {', '.join(sources)}); give transfer.groups.{name}=..")
            report["groups"][name] = src
            source = data["groups"][src]["model"]
            target = learner.agent.state_dict(keep_vars=False)
            with torch.no_grad():
                actor_in = _check_encoders(target, source, "actor_body.", name)
                obs_map = (_map(tr.obs_map, cfg.env.obs_features, target[actor_in].shape[1],
                                src_cfg.env.obs_features, source[actor_in].shape[1], "obs_map")
                           if tr.obs_map else None)
                actor = ("actor_body.", "actor_memory.", "head.")
                later = tr.layers == "all"
                # a share below 1 needs the head copied (config.validate): its fresh values
                head_fresh = ({k: v.clone() for k, v in target.items() if k.startswith("head.")}
                              if tr.head_share != 1.0 else {})
                copy_part(target, source, actor if tr.head == "copy" else actor[:2], obs_map,
                          name, report, later, first_memory)
                for k, v in head_fresh.items():
                    if f"{name}/{k}" in report["copied"]:  # shapes that differ stay fresh
                        target[k].mul_(tr.head_share).add_(v, alpha=1.0 - tr.head_share)
                        report["mixed"][f"{name}/{k}"] = tr.head_share
                if tr.head == "fresh":
                    report["fresh"] += [f"{name}/{k}" for k in target if k.startswith("head.")]
                if tr.critic == "copy":
                    critic_in = _check_encoders(target, source, "critic.", name)
                    crit_map: list[tuple[slice, slice]] | None
                    src_global = src_cfg.algo.critic == "global"
                    if tr.state_map:
                        crit_map = _map(
                            tr.state_map,
                            cfg.env.state_features if cfg.algo.critic == "global"
                            else cfg.env.obs_features, target[critic_in].shape[1],
                            src_cfg.env.state_features if src_global
                            else src_cfg.env.obs_features, source[critic_in].shape[1],
                            "state_map")
                    elif cfg.algo.critic == "local" and not src_global:
                        crit_map = obs_map
                    else:
                        crit_map = None
                    copy_part(target, source, ("critic.", "critic_memory."), crit_map, name,
                              report, later, first_memory)
                else:
                    report["fresh"] += [f"{name}/{k}" for k in target
                                        if k.startswith(("critic.", "critic_memory."))]
            learner.agent.load_state_dict(target)
        return report

    return apply
