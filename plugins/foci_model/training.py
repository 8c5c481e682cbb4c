"""Training the interaction model on `TrainingSample` lists.

    path = train(samples, ModelConfig(...), TrainingConfig(...), out_dir, progress=callback)
    paths = train_interactions(samples, model_cfg, train_cfg, out_dir)  # {"GOI": ..., "OOI": ...}

AdamW, cosine schedule to `lr_min`, gradient clipping; the first `goal_only_fraction` of the
steps optimise the goal term alone (stage 1), the rest the weighted sum (joint). Every
`checkpoint_every` steps a resumable snapshot `last.pt` is written; a run started again with the
same configs and data continues from it and ends with the same weights as an uninterrupted one.
The folder also gets `model.pt` (for inference), `loss_curve.png` and `metrics.json`.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from pydantic import BaseModel, ValidationError

from foci_core.errors import FociError
from foci_core.registry import Registry
from foci_core.se3_torch import geodesic_angle, rot6d_to_matrix
from foci_core.types import InteractionKind, TrainingSample

from . import checkpoint
from .config import ModelConfig, TrainingConfig
from .dataset import Batch, InteractionDataset
from .model import InteractionModel, build_model

ProgressCallback = Callable[[dict[str, Any]], None]


def parse_config(cls: type[BaseModel], value: Any, what: str) -> BaseModel:
    """A config from a model instance or a mapping; a validation failure becomes one line."""
    if isinstance(value, cls):
        return value
    if value is None:
        return cls()
    if not isinstance(value, Mapping):
        raise FociError(f"{what} must be a mapping, got {type(value).__name__}")
    try:
        return cls(**value)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"]) or "(root)"
        raise FociError(f"{what}.{key}: {err['msg']} (got {err.get('input')!r})") from None


def to_tensors(batch: Batch) -> dict[str, torch.Tensor | None]:
    return {
        "source": torch.from_numpy(batch.source),
        "target": torch.from_numpy(batch.target),
        "text": torch.from_numpy(batch.text),
        "poses": torch.from_numpy(batch.poses),
        "source_pose": None if batch.source_pose is None else torch.from_numpy(batch.source_pose),
    }


def cosine_lr(step: int, total: int, lr: float, lr_min: float) -> float:
    return lr_min + (lr - lr_min) * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / max(total, 1)))


def data_fingerprint(dataset: InteractionDataset) -> str:
    """Identifies the data a snapshot was trained on, so a resume on other data is refused."""
    h = hashlib.sha256()
    h.update(dataset.poses.tobytes())
    h.update(dataset.text.tobytes())
    for cloud in (*dataset.sources, *dataset.targets):
        h.update(np.ascontiguousarray(cloud).tobytes())
    return h.hexdigest()[:16]


def goal_errors(model: InteractionModel, dataset: InteractionDataset, num_points: int, seed: int) -> dict[str, float]:
    """Mean translation (m) and rotation (deg) error of the most likely goal on the given data."""
    rng = np.random.default_rng(seed)
    model.eval()
    t_err, r_err = [], []
    for start in range(0, len(dataset), 32):
        idx = list(range(start, min(start + 32, len(dataset))))
        b = to_tensors(dataset.batch(idx, num_points, rng, None))
        pred = model.predict(b["source"], b["target"], b["text"], b["source_pose"], samples=1)[:, 0, -1]
        true = b["poses"][:, -1]
        t_err.append((pred[:, :3] - true[:, :3]).norm(dim=-1))
        r_err.append(geodesic_angle(rot6d_to_matrix(pred[:, 3:]), rot6d_to_matrix(true[:, 3:])))
    return {"goal_translation_error_m": float(torch.cat(t_err).mean()),
            "goal_rotation_error_deg": float(torch.rad2deg(torch.cat(r_err)).mean())}


def plot_loss_curve(history: list[dict[str, float]], path: Path, title: str, stage1_end: int = 0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([h["step"] for h in history])
    names = [k for k in ("total", "goal", "traj") if history and k in history[0]]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
    window = max(1, len(history) // 50)
    for ax, name in zip(axes[0], names):
        values = np.array([h[name] for h in history])
        ax.plot(steps, values, alpha=0.3, lw=0.8)
        if window > 1:
            smooth = np.convolve(values, np.ones(window) / window, mode="valid")
            ax.plot(steps[window - 1:], smooth, lw=1.5)
        if stage1_end > 0:  # where the goal-only stage ends and joint training begins
            ax.axvline(stage1_end, color="grey", ls="--", lw=0.8)
        ax.set_title(name)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


class _Bar:
    """A rich progress bar on stderr showing the loss; a no-op when switched off."""

    def __init__(self, enabled: bool, total: int, label: str, done: int):
        self.progress = None
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("loss {task.fields[loss]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=Console(stderr=True))
        self.task = self.progress.add_task(label, total=total, completed=done, loss="-")
        self.progress.start()

    def update(self, step: int, loss: float) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=step, loss=f"{loss:.4f}")

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def train(samples: Sequence[TrainingSample], model_cfg: ModelConfig | Mapping | None = None,
          train_cfg: TrainingConfig | Mapping | None = None, out_dir: str | Path = "model",
          progress: ProgressCallback | None = None, resume: bool = True, show_progress: bool = True,
          registry: Registry | None = None, label: str | None = None) -> Path:
    """Train one model on samples of one interaction kind; return the path of `model.pt`.

    `progress` is called after every step with {"step", "total_steps", "loss", "lr", <terms>}.
    """
    model_cfg = parse_config(ModelConfig, model_cfg, "model")
    train_cfg = parse_config(TrainingConfig, train_cfg, "training")
    out_dir = Path(out_dir)
    snapshot_path = out_dir / checkpoint.SNAPSHOT_NAME
    final_path = out_dir / checkpoint.FINAL_NAME

    previous_threads = torch.get_num_threads()
    if train_cfg.threads:
        torch.set_num_threads(train_cfg.threads)
    try:
        # Module initialisation draws from torch's global generator: fork it so the caller's
        # state is untouched and the weights depend only on the seed.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(train_cfg.seed)
            return _train(samples, model_cfg, train_cfg, out_dir, snapshot_path, final_path, progress,
                          resume, show_progress, registry, label)
    finally:
        torch.set_num_threads(previous_threads)


def _train(samples, model_cfg: ModelConfig, train_cfg: TrainingConfig, out_dir: Path, snapshot_path: Path,
           final_path: Path, progress, resume, show_progress, registry, label) -> Path:
    built = build_model(model_cfg, registry)
    model = built.model
    instructions = sorted({s.instruction for s in samples})
    embeddings = built.text_encoder.encode(instructions) if instructions else np.zeros((0, built.text_encoder.dim))
    text_cache = {text: emb for text, emb in zip(instructions, embeddings)}
    dataset = InteractionDataset(samples, model_cfg.horizon, text_cache, need_source_pose=model_cfg.pose_features)
    stats = dataset.statistics()
    model.set_normalisation(stats["cloud_scale"], stats["pos_mean"], stats["pos_scale"])

    steps_per_epoch = math.ceil(len(dataset) / train_cfg.batch_size)
    total = train_cfg.steps or train_cfg.epochs * steps_per_epoch
    goal_only_steps = int(train_cfg.goal_only_fraction * total)
    fingerprint = {"model": model_cfg.model_dump(mode="json"), "training": train_cfg.model_dump(mode="json"),
                   "data": data_fingerprint(dataset)}
    fingerprint["training"].pop("checkpoint_every")
    fingerprint["training"].pop("threads")

    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=train_cfg.lr, weight_decay=train_cfg.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: cosine_lr(s, total, train_cfg.lr, train_cfg.lr_min) / train_cfg.lr)
    rng = np.random.default_rng(train_cfg.seed)
    mask_generator = torch.Generator().manual_seed(train_cfg.seed)
    history: list[dict[str, float]] = []
    step, epoch_order, epoch_pos = 0, rng.permutation(len(dataset)), 0
    seconds_before = 0.0

    if resume and snapshot_path.is_file():
        snap = checkpoint.read(snapshot_path)
        if snap.get("fingerprint") != fingerprint:
            raise FociError(f"{snapshot_path} was written by a run with other configs or data; "
                            "pass resume=False (or use another output folder) to start afresh")
        model.load_state_dict(snap["state_dict"])
        optimizer.load_state_dict(snap["optimizer"])
        scheduler.load_state_dict(snap["scheduler"])
        rng.bit_generator.state = snap["numpy_rng"]
        mask_generator.set_state(snap["mask_rng"])
        torch.set_rng_state(snap["torch_rng"])
        step, history = snap["step"], snap["history"]
        epoch_order, epoch_pos = np.asarray(snap["epoch_order"]), snap["epoch_pos"]
        seconds_before = snap.get("seconds", 0.0)
        if step >= total and final_path.is_file():
            return final_path

    def contents(extra: dict[str, Any]) -> dict[str, Any]:
        return {"kind": dataset.kind.value, "model_config": model_cfg.model_dump(mode="json"),
                "resolved": built.resolved, "training_config": train_cfg.model_dump(mode="json"),
                "statistics": stats, "text_cache": {k: torch.from_numpy(np.asarray(v, dtype=np.float32))
                                                    for k, v in text_cache.items()},
                "state_dict": model.state_dict(), "step": step, "total_steps": total,
                "history": history, "fingerprint": fingerprint, "num_samples": len(dataset),
                "tasks": sorted({s.task for s in samples}), **extra}

    def snapshot() -> None:
        checkpoint.save(contents({
            "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
            "numpy_rng": rng.bit_generator.state, "mask_rng": mask_generator.get_state(),
            "torch_rng": torch.get_rng_state(), "epoch_order": epoch_order.tolist(), "epoch_pos": epoch_pos,
            "seconds": seconds_before + time.perf_counter() - started}), snapshot_path)

    label = label or f"training {dataset.kind.value}"
    bar = _Bar(show_progress, total, label, step)
    aug = train_cfg.augmentation
    weights = train_cfg.loss_weights.model_dump()
    started = time.perf_counter()
    model.train()
    try:
        while step < total:
            if epoch_pos >= len(epoch_order):
                epoch_order, epoch_pos = rng.permutation(len(dataset)), 0
            idx = epoch_order[epoch_pos:epoch_pos + train_cfg.batch_size]
            epoch_pos += len(idx)
            b = to_tensors(dataset.batch(idx.tolist(), model_cfg.num_points, rng, aug))
            terms = model.loss(b["source"], b["target"], b["text"], b["poses"], b["source_pose"],
                               mask_ratio=aug.token_mask_ratio, generator=mask_generator)
            named = {k: v for k, v in terms.items() if k != "total"}
            if step < goal_only_steps and "goal" in named:
                loss = weights["goal"] * named["goal"]
            else:
                loss = sum(weights.get(k, 1.0) * v for k, v in named.items())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, train_cfg.grad_clip)
            lr = optimizer.param_groups[0]["lr"]
            optimizer.step()
            scheduler.step()
            step += 1
            record = {"step": step, "total": float(loss.detach()), "lr": lr,
                      **{k: float(v.detach()) for k, v in named.items()}}
            history.append(record)
            bar.update(step, record["total"])
            if progress is not None:
                progress({**record, "loss": record["total"], "total_steps": total})
            if step % train_cfg.checkpoint_every == 0 and step < total:
                snapshot()
    finally:
        bar.close()

    seconds = seconds_before + time.perf_counter() - started
    metrics = {"kind": dataset.kind.value, "steps": total, "samples": len(dataset), "seconds": round(seconds, 2),
               "final_loss": float(np.mean([h["total"] for h in history[-max(1, steps_per_epoch):]])),
               **goal_errors(model, dataset, model_cfg.num_points, train_cfg.seed)}
    snapshot()
    checkpoint.save(contents({"metrics": metrics}), final_path)
    plot_loss_curve(history, out_dir / "loss_curve.png", f"{label} ({len(dataset)} samples)",
                    goal_only_steps if any("goal" in h for h in history) else 0)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return final_path


def train_interactions(samples: Sequence[TrainingSample], model_cfg: ModelConfig | Mapping | None = None,
                       train_cfg: TrainingConfig | Mapping | None = None, out_dir: str | Path = "models",
                       progress: ProgressCallback | None = None, resume: bool = True,
                       show_progress: bool = True, registry: Registry | None = None) -> dict[str, Path]:
    """One model per interaction kind present (multi-task across tasks): out_dir/goi, out_dir/ooi."""
    by_kind: dict[InteractionKind, list[TrainingSample]] = {}
    for s in samples:
        by_kind.setdefault(InteractionKind(s.kind), []).append(s)
    if not by_kind:
        raise FociError("no training samples: the dataset is empty")
    paths = {}
    for kind in (InteractionKind.GOI, InteractionKind.OOI):
        if kind not in by_kind:
            continue
        callback = None if progress is None else (lambda rec, k=kind.value: progress({**rec, "kind": k}))
        paths[kind.value] = train(by_kind[kind], model_cfg, train_cfg, Path(out_dir) / kind.value.lower(),
                                  progress=callback, resume=resume, show_progress=show_progress,
                                  registry=registry, label=f"training {kind.value}")
    return paths
