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
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import BaseModel, ValidationError

from foci_core.errors import FociError
from foci_core.files import write_json_atomic
from foci_core.geometry.se3_torch import geodesic_angle, rot6d_to_matrix
from foci_core.plugins.registry import Registry
from foci_core.types import InteractionKind, TrainingSample

from . import checkpoint
from .config import ModelConfig, TrainingConfig
from .dataset import Batch, InteractionDataset
from .model import GivenParts, InteractionModel, build_model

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
    return {
        "goal_translation_error_m": float(torch.cat(t_err).mean()),
        "goal_rotation_error_deg": float(torch.rad2deg(torch.cat(r_err)).mean()),
    }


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
            ax.plot(steps[window - 1 :], smooth, lw=1.5)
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
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("loss {task.fields[loss]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(stderr=True),
        )
        self.task = self.progress.add_task(label, total=total, completed=done, loss="-")
        self.progress.start()

    def update(self, step: int, loss: float) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=step, loss=f"{loss:.4f}")

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def train(
    samples: Sequence[TrainingSample],
    model_cfg: ModelConfig | Mapping | None = None,
    train_cfg: TrainingConfig | Mapping | None = None,
    out_dir: str | Path = "model",
    progress: ProgressCallback | None = None,
    resume: bool = True,
    show_progress: bool = True,
    registry: Registry | None = None,
    label: str | None = None,
    given: GivenParts | None = None,
) -> Path:
    """Train one model on samples of one interaction kind; return the path of `model.pt`.

    `progress` is called after every step with {"step", "total_steps", "loss", "lr", <terms>}.
    """
    model_cfg = parse_config(ModelConfig, model_cfg, "model")
    train_cfg = parse_config(TrainingConfig, train_cfg, "training")
    if model_cfg.horizon == "auto":  # fixed now, from the segments this model learns
        from .horizon import auto_horizon

        model_cfg = model_cfg.model_copy(update={"horizon": auto_horizon(samples, model_cfg)})
    previous_threads = torch.get_num_threads()
    if train_cfg.threads:
        torch.set_num_threads(train_cfg.threads)
    try:
        # Module initialisation draws from torch's global generator: fork it so the caller's
        # state is untouched and the weights depend only on the seed.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(train_cfg.seed)
            run = TrainingRun(samples, model_cfg, train_cfg, Path(out_dir), registry, label, given)
            if resume and run.resume():
                return run.final_path
            run.optimise(progress, show_progress)
            return run.finish()
    finally:
        torch.set_num_threads(previous_threads)


class TrainingRun:
    """One training run's state, in the order it is used: the data and the model, the optimiser
    and its schedule, the random streams, then the step, the epoch order and the loss history
    (all of which a snapshot keeps, so a resumed run ends where an uninterrupted one does)."""

    def __init__(
        self,
        samples: Sequence[TrainingSample],
        model_cfg: ModelConfig,
        train_cfg: TrainingConfig,
        out_dir: Path,
        registry: Registry | None = None,
        label: str | None = None,
        given: GivenParts | None = None,
    ):
        self.samples, self.model_cfg, self.cfg, self.out_dir = samples, model_cfg, train_cfg, out_dir
        self.snapshot_path = out_dir / checkpoint.SNAPSHOT_NAME
        self.final_path = out_dir / checkpoint.FINAL_NAME
        self._build(registry, given)
        self.steps_per_epoch = math.ceil(len(self.dataset) / train_cfg.batch_size)
        self.total = train_cfg.steps or train_cfg.epochs * self.steps_per_epoch
        self.goal_only_steps = int(train_cfg.goal_only_fraction * self.total)
        self.fingerprint = {
            "model": model_cfg.model_dump(mode="json"),
            "training": train_cfg.model_dump(mode="json"),
            "data": data_fingerprint(self.dataset),
        }
        self.fingerprint["training"].pop("checkpoint_every")
        self.fingerprint["training"].pop("threads")
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.params, lr=train_cfg.lr, weight_decay=train_cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, lambda s: cosine_lr(s, self.total, train_cfg.lr, train_cfg.lr_min) / train_cfg.lr
        )
        self.rng = np.random.default_rng(train_cfg.seed)
        self.mask_generator = torch.Generator().manual_seed(train_cfg.seed)
        self.weights = train_cfg.loss_weights.model_dump()
        self.history: list[dict[str, float]] = []
        self.step, self.epoch_order, self.epoch_pos = 0, self.rng.permutation(len(self.dataset)), 0
        self.seconds_before = 0.0
        self.started = time.perf_counter()
        self.label = label or f"training {self.dataset.kind.value}"

    def _build(self, registry: Registry | None, given: GivenParts | None) -> None:
        """The model, the instruction embeddings and the dataset, normalised by its statistics."""
        built = build_model(self.model_cfg, registry, given)
        self.model, self.resolved = built.model, built.resolved
        instructions = sorted({s.instruction for s in self.samples})
        embeddings = built.text_encoder.encode(instructions) if instructions else np.zeros((0, built.text_encoder.dim))
        self.text_cache = {text: emb for text, emb in zip(instructions, embeddings)}
        self.dataset = InteractionDataset(
            self.samples, self.model_cfg.horizon, self.text_cache, need_source_pose=self.model_cfg.pose_features
        )
        self.stats = self.dataset.statistics()
        self.model.set_normalisation(self.stats["cloud_scale"], self.stats["pos_mean"], self.stats["pos_scale"])

    def resume(self) -> bool:
        """Continue from the snapshot, if there is one; True when that run had already finished."""
        if not self.snapshot_path.is_file():
            return False
        snap = checkpoint.read(self.snapshot_path)
        if snap.get("fingerprint") != self.fingerprint:
            raise FociError(
                f"{self.snapshot_path} was written by a training with other configs or data; "
                "train afresh with `foci train --fresh` (or another --out; resume=False from Python)"
            )
        self.model.load_state_dict(snap["state_dict"])
        self.optimizer.load_state_dict(snap["optimizer"])
        self.scheduler.load_state_dict(snap["scheduler"])
        self.rng.bit_generator.state = snap["numpy_rng"]
        self.mask_generator.set_state(snap["mask_rng"])
        torch.set_rng_state(snap["torch_rng"])
        self.step, self.history = snap["step"], snap["history"]
        self.epoch_order, self.epoch_pos = np.asarray(snap["epoch_order"]), snap["epoch_pos"]
        self.seconds_before = snap.get("seconds", 0.0)
        return self.step >= self.total and self.final_path.is_file()

    def _contents(self, extra: dict[str, Any]) -> dict[str, Any]:
        return {
            "kind": self.dataset.kind.value,
            "model_config": self.model_cfg.model_dump(mode="json"),
            "resolved": self.resolved,
            "training_config": self.cfg.model_dump(mode="json"),
            "statistics": self.stats,
            "text_cache": {k: torch.from_numpy(np.asarray(v, dtype=np.float32)) for k, v in self.text_cache.items()},
            "state_dict": self.model.state_dict(),
            "step": self.step,
            "total_steps": self.total,
            "history": self.history,
            "fingerprint": self.fingerprint,
            "num_samples": len(self.dataset),
            "tasks": sorted({s.task for s in self.samples}),
            **extra,
        }

    def seconds(self) -> float:
        return self.seconds_before + time.perf_counter() - self.started

    def snapshot(self) -> None:
        checkpoint.save(
            self._contents(
                {
                    "optimizer": self.optimizer.state_dict(),
                    "scheduler": self.scheduler.state_dict(),
                    "numpy_rng": self.rng.bit_generator.state,
                    "mask_rng": self.mask_generator.get_state(),
                    "torch_rng": torch.get_rng_state(),
                    "epoch_order": self.epoch_order.tolist(),
                    "epoch_pos": self.epoch_pos,
                    "seconds": self.seconds(),
                }
            ),
            self.snapshot_path,
        )

    def _next_batch(self) -> dict[str, torch.Tensor | None]:
        if self.epoch_pos >= len(self.epoch_order):
            self.epoch_order, self.epoch_pos = self.rng.permutation(len(self.dataset)), 0
        idx = self.epoch_order[self.epoch_pos : self.epoch_pos + self.cfg.batch_size]
        self.epoch_pos += len(idx)
        return to_tensors(self.dataset.batch(idx.tolist(), self.model_cfg.num_points, self.rng, self.cfg.augmentation))

    def _train_step(self) -> dict[str, float]:
        """One optimiser step; the goal term alone during the goal-only stage, else the weighted sum."""
        b = self._next_batch()
        terms = self.model.loss(
            b["source"],
            b["target"],
            b["text"],
            b["poses"],
            b["source_pose"],
            mask_ratio=self.cfg.augmentation.token_mask_ratio,
            generator=self.mask_generator,
        )
        named = {k: v for k, v in terms.items() if k != "total"}
        weights = self.weights
        if self.step < self.goal_only_steps and "goal" in named:
            loss = weights["goal"] * named["goal"]
        else:
            loss = sum(weights.get(k, 1.0) * v for k, v in named.items())
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.cfg.grad_clip)
        lr = self.optimizer.param_groups[0]["lr"]
        self.optimizer.step()
        self.scheduler.step()
        self.step += 1
        record = {
            "step": self.step,
            "total": float(loss.detach()),
            "lr": lr,
            **{k: float(v.detach()) for k, v in named.items()},
        }
        if not np.isfinite(record["total"]):  # nothing is learnt from here on: stop, and say why
            raise FociError(
                f"{self.label}: the loss is {record['total']} at step {self.step}; nothing can be "
                "learnt from it: look for NaN or infinite values in the demos, or lower the "
                "learning rate"
            )
        self.history.append(record)
        return record

    def optimise(self, progress: ProgressCallback | None = None, show_progress: bool = True) -> None:
        """Steps to the end, with a snapshot every `checkpoint_every` steps."""
        bar = _Bar(show_progress, self.total, self.label, self.step)
        self.started = time.perf_counter()
        self.model.train()
        try:
            while self.step < self.total:
                record = self._train_step()
                bar.update(self.step, record["total"])
                if progress is not None:
                    progress({**record, "loss": record["total"], "total_steps": self.total})
                if self.step % self.cfg.checkpoint_every == 0 and self.step < self.total:
                    self.snapshot()
        finally:
            bar.close()

    def finish(self) -> Path:
        """Metrics, the last snapshot, model.pt, the loss curve and metrics.json."""
        history, dataset = self.history, self.dataset
        metrics = {
            "kind": dataset.kind.value,
            "steps": self.total,
            "samples": len(dataset),
            "seconds": round(self.seconds(), 2),
            "final_loss": float(np.mean([h["total"] for h in history[-max(1, self.steps_per_epoch) :]])),
            **goal_errors(self.model, dataset, self.model_cfg.num_points, self.cfg.seed),
        }
        self.snapshot()
        checkpoint.save(self._contents({"metrics": metrics}), self.final_path)
        plot_loss_curve(
            history,
            self.out_dir / "loss_curve.png",
            f"{self.label} ({len(dataset)} samples)",
            self.goal_only_steps if any("goal" in h for h in history) else 0,
        )
        write_json_atomic(self.out_dir / "metrics.json", metrics)
        return self.final_path


def train_interactions(
    samples: Sequence[TrainingSample],
    model_cfg: ModelConfig | Mapping | None = None,
    train_cfg: TrainingConfig | Mapping | None = None,
    out_dir: str | Path = "models",
    progress: ProgressCallback | None = None,
    resume: bool = True,
    show_progress: bool = True,
    registry: Registry | None = None,
    given: GivenParts | None = None,
) -> dict[str, Path]:
    """One model per interaction kind present (multi-task across tasks): out_dir/goi, out_dir/ooi;
    with `horizon: auto`, each its own horizon, from its own segments."""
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
        paths[kind.value] = train(
            by_kind[kind],
            model_cfg,
            train_cfg,
            Path(out_dir) / kind.value.lower(),
            progress=callback,
            resume=resume,
            show_progress=show_progress,
            registry=registry,
            label=f"training {kind.value}",
            given=given,
        )
    return paths
