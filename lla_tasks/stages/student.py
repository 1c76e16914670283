"""``lla student``: distil the teacher into the token-driven student, then compare executors.

Training clips (``train_clips``): every retargeted clip of the train split (default), or the
executable clips of ``<filter_dir>/<robot>/executable.parquet`` in the train split (the
paper's setting, ``params-paper.yaml``; every retargeted clip when the filter kept none or has
not run, as the tokenizer stage does); each with its robot- and human-side tokens from
``<tokens_dir>``.
DAgger (:mod:`lla_tasks.control.student.dagger`) writes under ``<out_dir>/<robot>/``::

    policy.pt                the student (weights incl. frozen codebook vectors, timing, sim)
    checkpoints/             iter_<i>.pt + data_<i>.npz every iteration (resume points)
    curves.csv, config.yaml  one row per DAgger iteration; the resolved config
    rollouts/<clip>.mcap     reference-free token executions (Foxglove)

Evaluation on the held-out executable clips (``heldout_splits``; the training clips when
there are none), same clips, deterministic frame-0 starts, same seed:

- ``teacher``: the teacher tracking the dense reference;
- ``student_tokens``: the student with g_track fully masked (tokens + phase only);
- ``student_unmasked``: the student with g_track unmasked (posterior mean);
- ``decode_track``: tokens → tokenizer robot decoder → reference → teacher (the reference is
  aligned to the clip's first root pose; MPJPE against the clip, success = no termination
  while tracking the decoded reference and MPJPE under the threshold);
- ``student_runtime``: the run-time path itself (:class:`TokenRuntime`: no reference at all,
  standing start, fall = anchor height/tilt); MPJPE afterwards against the clip aligned to
  the standing start.

The first three run in ``TrackingEnv`` (success = no reference-relative termination and
MPJPE < threshold). With ``randomized_episodes`` > 0 the teacher, both students and
decode-then-track run again, that many episodes per clip under the teacher's domain
randomisation and reset noise, the same seeds for every row (``randomized`` in the report,
with the acceptance ratios of the issue: tokens-only success ≥ 0.8× the teacher's and MPJPE
≤ 1.3×). Writes ``<reports_dir>/student.{json,md}``, ``student_curves.{csv,png}``.
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lla_tasks.config import to_mapping
from lla_tasks.control.student.config import StudentConfig
from lla_tasks.errors import ConfigError
from lla_tasks.io.atomic import (
    atomic_write_json,
    atomic_write_text,
    json_safe,
    remove_stale_temporaries,
)

__all__ = ["StudentConfig", "select_clips", "align_reference", "evaluate", "per_clip_summary",
           "run"]

log = logging.getLogger(__name__)


def _executable(cfg: StudentConfig) -> set[str] | None:
    """Executable clip ids of the filter table; ``None`` when absent or none kept."""
    path = Path(cfg.filter_dir) / cfg.robot / "executable.parquet"
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["clip_id", "executable"]).to_pydict()
    keep = {c for c, e in zip(t["clip_id"], t["executable"], strict=True) if e}
    return keep or None


def select_clips(cfg: StudentConfig) -> dict:
    """Training and evaluation clip ids, and where they came from (fails fast)."""
    qpos_dir = Path(cfg.retarget_dir) / cfg.robot / "qpos"
    retargeted = {p.stem for p in qpos_dir.glob("*.npy") if not p.name.startswith(".")}
    if not retargeted:
        raise ConfigError(f"no retargeted clips under {qpos_dir} (run `lla retarget` first)")
    table = Path(cfg.tokens_dir) / "tokens.parquet"
    if not table.is_file():
        raise ConfigError(f"no tokens at {table} (run `lla tokenizer` first)")
    import pyarrow.parquet as pq

    t = pq.read_table(table, columns=["clip_id", "split", "embodiment"]).to_pydict()
    split = {c: s for c, s, e in zip(t["clip_id"], t["split"], t["embodiment"], strict=True)
             if e == "robot"}
    executable = _executable(cfg)
    pool = sorted((executable or retargeted) & retargeted & set(split))
    if not pool:
        raise ConfigError("no clip has both a retargeted motion and robot tokens")
    train = [c for c in pool if split[c] == "train"] or pool
    held = [c for c in pool if split[c] in cfg.heldout_splits]
    evaluated = held or train
    if cfg.eval_max_clips:
        evaluated = evaluated[: cfg.eval_max_clips]
    source = "filter executable" if executable else "all retargeted (no filter output)"
    if cfg.train_clips == "retargeted":
        train = sorted(c for c in retargeted & set(split) if split[c] == "train") or train
        source = f"all retargeted train clips (train_clips: retargeted); evaluated: {source}"
    return {"train": train, "eval": evaluated, "heldout": bool(held), "source": source}


def _tokens(cfg: StudentConfig, clip_ids: list[str]) -> Any:
    from lla_tasks.control.student.dagger import ClipTokens
    from lla_tasks.tokenizer.tokens import tokens_path

    robot, human = [], []
    for c in clip_ids:
        r = np.load(tokens_path(cfg.tokens_dir, "robot", c)).astype(np.int64)
        hp = tokens_path(cfg.tokens_dir, "human", c)
        robot.append(r)
        human.append(np.load(hp).astype(np.int64) if hp.is_file() else r)
    return ClipTokens(tuple(robot), tuple(human))


def _codebooks(tok: Any) -> Any:
    """``(N, K, d)`` frozen code vectors of the tokenizer."""
    import torch

    return torch.stack([vq.codebook.detach().float().cpu() for vq in tok.model.quantizer.codebooks])


def align_reference(qpos: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``qpos`` ``(T, nq)`` turned about z and shifted in x, y so that its first root pose has
    the heading and ground position of ``start`` ``(nq,)`` (a rigid motion of the clip)."""
    from lla_tasks.motion.rotations import quat_yaw
    from lla_tasks.sim.quat import quat_from_axis_angle, quat_mul

    d = float(quat_yaw(start[3:7]) - quat_yaw(qpos[0, 3:7]))
    c, s = np.cos(d), np.sin(d)
    out = qpos.copy()
    xy = qpos[:, :2] - qpos[0, :2]
    out[:, 0] = c * xy[:, 0] - s * xy[:, 1] + start[0]
    out[:, 1] = s * xy[:, 0] + c * xy[:, 1] + start[1]
    rot = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), d)
    out[:, 3:7] = quat_mul(np.broadcast_to(rot, (len(qpos), 4)), qpos[:, 3:7])
    return out


def per_clip_summary(results: list) -> dict:
    """``{clip_id: {episodes, success_rate, mpjpe_mm, reasons}}`` over every episode of each
    clip (in first-seen order), so that several episodes per clip are all counted."""
    from lla_tasks.sim.rollout import summarize_per_clip

    return {c: {"episodes": s["episodes"], "success_rate": s["success_rate"],
                "mpjpe_mm": round(s["mpjpe_mm"], 2), "reasons": s["reasons"]}
            for c, s in summarize_per_clip(results).items()}


def _row(name: str, results: list, extra: dict | None = None) -> dict:
    from lla_tasks.sim.rollout import summarize

    s = summarize(results)
    return {"controller": name, "episodes": s["episodes"], "success_rate": s["success_rate"],
            "mpjpe_mm": s["mpjpe_mm"], "survival": s["survival"], "reasons": s["reasons"],
            "per_clip": per_clip_summary(results), **(extra or {})}


def _scored_reason(mpjpe_mm: float, ee_height_m: float, cfg: StudentConfig) -> str:
    """Verdict of a rollout that stayed up, scored after the fact against the clip:
    ``end_effector_height`` (an ankle or wrist strayed more than ``end_effector_height_m``
    in height at some step), ``mpjpe`` (mean error over the threshold) or ``ok``."""
    if ee_height_m > cfg.end_effector_height_m:
        return "end_effector_height"
    return "mpjpe" if mpjpe_mm > cfg.mpjpe_threshold_mm else "ok"


def _decoded_references(sim, tok, refs, tokens) -> list:
    """Each clip's robot tokens → tokenizer robot decoder → reference at the control rate,
    aligned to the clip's first root pose (one per clip, named by its clip id)."""
    from lla_tasks.sim.reference import ReferenceMotion, resample_qpos
    from lla_tasks.tokenizer.decode import tokens_to_robot

    fps = 1.0 / sim.control_dt
    decoded = []
    for ref, ids in zip(refs, tokens.robot, strict=True):
        q = resample_qpos(tokens_to_robot(tok, ids, model=sim.model).qpos, 20.0, fps)
        decoded.append(ReferenceMotion.from_qpos(sim, align_reference(q, ref.qpos[0]), fps,
                                                 ref.clip_id))
    return decoded


def _decode_track(sim, sim_cfg, teacher, decoded, refs, cfg: StudentConfig,
                  episodes: int = 1, randomize: bool = False) -> dict:
    """The teacher tracking the decoded references (:func:`_decoded_references`); MPJPE and
    the end-effector check against the clips ``refs``.

    ``episodes`` per clip, with ``randomize`` the same seeds as :func:`_tracking_rows` (the
    same clip-major job order through ``rollout_clips``)."""
    from lla_tasks.control.student.runtime import tracking_errors
    from lla_tasks.sim.rollout import PolicyController, RolloutResult, rollout_clips

    res = rollout_clips(sim, sim_cfg, decoded, PolicyController(teacher), float("inf"),
                        episodes=episodes, randomize=randomize, seed=cfg.seed,
                        record=[r.clip_id for r in decoded], record_episodes=episodes)
    out = []
    for r, ref in zip(res, [ref for ref in refs for _ in range(episodes)], strict=True):
        tracked = r.record.body_pos[:, sim.tracked_bodies - 1]  # record excludes the world
        err, ee = tracking_errors(sim, tracked[1:], ref.qpos[1:])
        reason = r.reason if r.reason != "ok" else _scored_reason(err, ee, cfg)
        out.append(RolloutResult(r.clip_id, reason == "ok", reason, r.reasons, ref.num_frames,
                                 r.steps, err, float("nan"), "decode_track", r.episode))
    return _row("decode-then-track (tokens -> decoder -> teacher)", out,
                {"mpjpe_vs_decoded_mm": float(np.mean([r.mpjpe_mm for r in res]))})


def _runtime(sim, policy, refs, tokens, cfg: StudentConfig, log_dir: Path) -> dict:
    """The reference-free run-time path on every evaluated clip (+ MCAP logs)."""
    from lla_tasks.control.student.runtime import TokenRuntime, tracking_errors
    from lla_tasks.sim.mcap_log import write_rollout_mcap
    from lla_tasks.sim.rollout import RolloutResult

    rt = TokenRuntime(sim, policy, cfg.fall_height_fraction, cfg.fall_tilt_deg)
    out = []
    for k, (ref, ids) in enumerate(zip(refs, tokens.robot, strict=True)):
        roll = rt.run(ids)
        target = align_reference(ref.qpos, roll.qpos[0])
        err, ee = tracking_errors(sim, roll.tracked_pos[1:], target[1:])
        reason = roll.reason if roll.fell else _scored_reason(err, ee, cfg)
        out.append(RolloutResult(ref.clip_id, reason == "ok", reason, [roll.reason],
                                 ref.num_frames, roll.steps, err, float("nan"), "runtime"))
        if k < cfg.log_rollouts:
            meta = {"clip_id": ref.clip_id, "robot": cfg.robot, "controller": "student tokens "
                    "only (reference-free runtime)", "success": reason == "ok",
                    "reason": reason, "mpjpe_mm": round(err, 2), "steps": roll.steps}
            write_rollout_mcap(log_dir / f"{ref.clip_id}.mcap", sim, roll.record, meta)
    return _row("student, run-time path (no reference in the env)", out)


def _tracking_rows(sim, sim_cfg, teacher, policy, refs, by_clip: dict, cfg: StudentConfig,
                   episodes: int = 1, randomize: bool = False) -> dict:
    """Teacher on the dense reference, student tokens-only and unmasked in ``TrackingEnv``:
    the same clips, episodes and seeds for all three."""
    from lla_tasks.control.student.policy import StudentController
    from lla_tasks.sim.rollout import PolicyController, rollout_clips

    def roll(ctrl):
        return rollout_clips(sim, sim_cfg, refs, ctrl, cfg.mpjpe_threshold_mm,
                             episodes=episodes, randomize=randomize, seed=cfg.seed)

    rows = {"teacher": _row("teacher (dense reference)", roll(PolicyController(teacher)))}
    for key, mode in (("student_tokens", "tokens"), ("student_unmasked", "unmasked")):
        ctrl = StudentController(policy, by_clip, mode)
        rows[key] = _row(ctrl.name, roll(ctrl))
    return rows


def evaluate(cfg: StudentConfig, teacher_path: Path, policy_path: Path, tok: Any,
             clip_ids: list[str], log_dir: Path) -> tuple[dict, dict | None]:
    """The comparison table on ``clip_ids`` (see the module docstring), and the randomised
    comparison (``randomized_episodes`` per clip; ``None`` when 0)."""
    from lla_tasks.control.student.policy import load_student
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import load_reference
    from lla_tasks.sim.teacher import load_policy

    teacher, policy = load_policy(teacher_path), load_student(policy_path)
    sim_cfg = teacher.sim_config
    sim = build_sim_model(sim_cfg)
    qdir = Path(cfg.retarget_dir) / cfg.robot / "qpos"
    refs = [load_reference(sim, qdir / f"{c}.npy", c) for c in clip_ids]
    tokens = _tokens(cfg, clip_ids)
    by_clip = dict(zip(clip_ids, tokens.robot, strict=True))
    rows = _tracking_rows(sim, sim_cfg, teacher, policy, refs, by_clip, cfg)
    decoded = _decoded_references(sim, tok, refs, tokens)
    rows["decode_track"] = _decode_track(sim, sim_cfg, teacher, decoded, refs, cfg)
    log_dir.mkdir(parents=True, exist_ok=True)
    rows["student_runtime"] = _runtime(sim, policy, refs, tokens, cfg, log_dir)
    n = cfg.randomized_episodes
    if n == 0:
        return rows, None
    rnd = _tracking_rows(sim, sim_cfg, teacher, policy, refs, by_clip, cfg, n, randomize=True)
    rnd["decode_track"] = _decode_track(sim, sim_cfg, teacher, decoded, refs, cfg, n,
                                        randomize=True)
    return rows, {"episodes_per_clip": n, "table": rnd, "acceptance": _ratios(rnd)}


def _ratios(rows: dict) -> dict:
    t, s = rows["teacher"], rows["student_tokens"]
    sr = s["success_rate"] / t["success_rate"] if t["success_rate"] > 0 else None
    mr = s["mpjpe_mm"] / t["mpjpe_mm"] if t["mpjpe_mm"] > 0 else None
    vr = s["survival"] / t["survival"] if t["survival"] > 0 else None
    return {"success_ratio": sr, "mpjpe_ratio": mr, "survival_ratio": vr,
            "accepted": bool(sr is not None and sr >= 0.8 and mr is not None and mr <= 1.3),
            "criterion": "student tokens-only success >= 0.8 x teacher's and MPJPE <= 1.3 x"}


def _markdown(report: dict) -> str:
    lines = ["# Student controller: token-driven CVAE distilled with DAgger", "",
             f"Robot `{report['robot']}`; {report['clips']['train_count']} training clips "
             f"({report['clips']['source']}); evaluated on {len(report['clips']['eval'])} "
             f"{'held-out' if report['clips']['heldout'] else 'training (no held-out)'} clips, "
             f"frame-0 starts, seed {report['seed']}; success = no termination and MPJPE < "
             f"{report['threshold_mm']} mm.", "",
             "MPJPE is averaged over the steps survived; survival = share of the clip before "
             "the first termination (fall).", "",
             "| controller | success rate | MPJPE (mm) | survival |", "|---|---|---|---|"]
    fmt = lambda v, spec=".2f": "n/a" if v is None else format(v, spec)  # noqa: E731
    for r in report["table"].values():
        lines.append(f"| {r['controller']} | {fmt(r['success_rate'], '.3f')} | "
                     f"{fmt(r['mpjpe_mm'], '.1f')} | {fmt(r['survival'], '.3f')} |")
    a = report["acceptance"]
    lines += ["", f"Student tokens-only vs teacher: success ratio {fmt(a['success_ratio'])}, "
              f"MPJPE ratio {fmt(a['mpjpe_ratio'])}, survival ratio {fmt(a['survival_ratio'])} "
              f"({a['criterion']}: "
              f"{'met' if a['accepted'] else 'not met'}).", "",
              "Curves: `student_curves.csv`, `student_curves.png`.", ""]
    rnd = report.get("randomized")
    if rnd:
        lines += [f"## Randomised: {rnd['episodes_per_clip']} episodes per clip", "",
                  "Domain randomisation and reset noise of the teacher's sim config, the same "
                  "seeds for every controller.", "",
                  "| controller | success rate | MPJPE (mm) | survival |", "|---|---|---|---|"]
        for r in rnd["table"].values():
            lines.append(f"| {r['controller']} | {fmt(r['success_rate'], '.3f')} | "
                         f"{fmt(r['mpjpe_mm'], '.1f')} | {fmt(r['survival'], '.3f')} |")
        a = rnd["acceptance"]
        lines += ["", f"Success ratio {fmt(a['success_ratio'])}, MPJPE ratio "
                  f"{fmt(a['mpjpe_ratio'])} ({'met' if a['accepted'] else 'not met'}).", ""]
        lines += _per_clip_markdown(rnd["table"])
    return "\n".join(lines)


def _per_clip_markdown(table: dict) -> list[str]:
    """Success rate per clip (rows) and controller (columns)."""
    keys = [k for k, r in table.items() if r.get("per_clip")]
    if not keys:
        return []
    clips = list(dict.fromkeys(c for k in keys for c in table[k]["per_clip"]))
    lines = ["Success rate per clip:", "", "| clip | " + " | ".join(keys) + " |",
             "|---|" + "---|" * len(keys)]
    for c in clips:
        cells = [table[k]["per_clip"].get(c) for k in keys]
        lines.append(f"| {c} | " + " | ".join(
            "—" if v is None else f"{v['success_rate']:.2f}" for v in cells) + " |")
    return lines + [""]


def _plot_curves(csv_path: Path, png: Path) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lla_tasks.io.atomic import atomic_path

    with open(csv_path) as fh:
        rows = list(csv.DictReader(fh))
    it = [int(r["iteration"]) for r in rows]
    col = lambda k: [float(r[k]) if r[k] not in ("", "nan") else np.nan for r in rows]  # noqa
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.2))
    ax[0].plot(it, col("imitation_loss"), label="encoder path D(s, z~E)")
    if rows and "prior_imitation_loss" in rows[0]:
        ax[0].plot(it, col("prior_imitation_loss"), label="acting path D(s, μ_ρ)")
    ax[0].set(title="imitation ‖a_T − a_S‖²", xlabel="DAgger iteration", yscale="log")
    ax[0].legend()
    ax[1].plot(it, col("kl"))
    ax[1].set(title="KL(E ‖ ρ)", xlabel="DAgger iteration")
    ax[2].plot(it, col("eval_success"), label="tokens-only success")
    ax[2].plot(it, col("eval_survival"), label="tokens-only survival")
    ax[2].plot(it, [1 - v for v in col("rollout_fall_rate")], ":", label="DAgger rollout no-fall")
    ax[2].plot(it, col("beta"), "--", label="β")
    ax[2].set(title="training clips", xlabel="DAgger iteration", ylim=(-0.05, 1.05))
    ax[2].legend()
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def run(cfg: StudentConfig) -> dict:
    """Run the whole stage; returns the report (also ``<reports_dir>/student.json``)."""
    from lla_tasks.control.student.dagger import train_student
    from lla_tasks.motion.humanml3d import FPS
    from lla_tasks.tokenizer.tokens import load_tokenizer

    t0 = time.perf_counter()
    teacher_path = Path(cfg.teacher_dir) / cfg.robot / "policy.pt"
    if not teacher_path.is_file():
        raise ConfigError(f"no teacher policy at {teacher_path} (run `lla teacher` first)")
    clips = select_clips(cfg)  # fail fast before building anything
    tok = load_tokenizer(cfg.tokenizer_model_dir)
    out_dir, reports = Path(cfg.out_dir) / cfg.robot, Path(cfg.reports_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    reports.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)
    atomic_write_text(out_dir / "config.yaml", yaml.safe_dump(to_mapping(cfg), sort_keys=False))
    qdir = Path(cfg.retarget_dir) / cfg.robot / "qpos"
    train = [(c, np.load(qdir / f"{c}.npy")) for c in clips["train"]]
    summary = train_student(cfg, teacher_path, train, _tokens(cfg, clips["train"]),
                            _codebooks(tok), tok.cfg.downsample / FPS, out_dir,
                            extra_meta={"tokenizer": str(cfg.tokenizer_model_dir)})
    table, randomized = evaluate(cfg, teacher_path, out_dir / "policy.pt", tok, clips["eval"],
                                 out_dir / "rollouts")
    shutil.copyfile(out_dir / "curves.csv", reports / "student_curves.csv")
    _plot_curves(reports / "student_curves.csv", reports / "student_curves.png")
    report = {"robot": cfg.robot, "seed": cfg.seed, "threshold_mm": cfg.mpjpe_threshold_mm,
              "clips": {**clips, "train_count": len(clips["train"])}, "training": summary,
              "table": table, "acceptance": _ratios(table), "randomized": randomized,
              "seconds": round(time.perf_counter() - t0, 1)}
    report = json_safe(report)
    atomic_write_json(reports / "student.json", report)
    atomic_write_text(reports / "student.md", _markdown(report))
    return report
