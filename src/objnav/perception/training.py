"""``objnav perception train``: fit the segmenter to renders of the train houses.

Deterministic from a seed: the network's initialisation, the renders (poses from
``[seed, house_seed]``), the batch order and the augmentation of every epoch
(``torch.Generator`` seeded with ``seed`` and the epoch) are all fixed by it, on one
torch thread or several alike up to float reduction order. After every epoch the
state is saved atomically to ``<out>.partial.pt``; a run started again with the same
settings resumes from there (other settings: an error, never a silent mix). The val
loss of each epoch (on renders of the val houses, never used to pick an epoch or a
setting: the result is the last epoch) goes into ``<out stem>.curve.csv`` and a curve
``<out stem>.curve.png``; the final weights go to ``out``.

Training sees random crops (``crop_height`` x ``crop_width``) of the frames: the network is
fully convolutional, so it runs on whole frames afterwards, and a crop of a third of the
pixels costs a third of the backward pass, the bulk of the time on a CPU.

Loss (class imbalance: goal pixels are 9% of a frame, toilets 0.3%): cross-entropy with
class weights (inverse pixel frequency on the train renders to a power, capped) plus
the soft Dice loss of the goal classes, which counts a small object's pixels as much as
a bed's.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from objnav.clock import Span, StopWatch
from objnav.fileio import atomic_path, atomic_write_text
from objnav.perception.config import SegmenterTrainConfig
from objnav.perception.learned import WeightsError, network_input, save_weights
from objnav.perception.network import MobileNetV3LRASPP, SegmenterArch
from objnav.perception.records import EpochRow, TrainingRecord
from objnav.perception.renders import FrameSet
from objnav.stored import FieldCheck
from objnav.sim.categories import GOAL_CATEGORIES

NUM_CLASSES = len(GOAL_CATEGORIES) + 1
PARTIAL_SUFFIX = ".partial.pt"
CURVE_COLUMNS = ("epoch", "train_loss", "val_loss", "val_goal_miou", "seconds")
WARMUP_EPOCHS = 1
DICE_EPS = 1.0
EVAL_BATCH = 32
EPOCH_SEED_STRIDE = 1_000_003  # generator seed of epoch e: seed * stride + e


def untrained_network(tcfg: SegmenterTrainConfig) -> MobileNetV3LRASPP:
    """The network ``tcfg`` trains, freshly initialised (seed torch first for a fixed draw);
    benchmarks time it where no trained weights file exists."""
    return MobileNetV3LRASPP(SegmenterArch(num_classes=NUM_CLASSES, in_depth=tcfg.in_depth, width=tcfg.width,
                                           input_downsample=tcfg.input_downsample))


def class_weights(labels: np.ndarray, power: float, cap: float) -> torch.Tensor:
    """Inverse pixel frequency to ``power``, normalised so background weighs 1, capped at ``cap``."""
    freq = np.bincount(labels.ravel(), minlength=NUM_CLASSES).astype(np.float64)
    freq = np.maximum(freq / freq.sum(), 1e-6)
    w = (freq[0] / freq) ** power
    return torch.as_tensor(np.minimum(w, cap), dtype=torch.float32)


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor,
                      dice_weight: float) -> torch.Tensor:
    """Weighted cross-entropy + ``dice_weight`` x soft Dice over the goal classes present."""
    ce = F.cross_entropy(logits, labels, weight=weights)
    if dice_weight <= 0:
        return ce
    prob = torch.softmax(logits, dim=1)[:, 1:]
    onehot = F.one_hot(labels, NUM_CLASSES).permute(0, 3, 1, 2)[:, 1:].float()
    inter = (prob * onehot).sum(dim=(0, 2, 3))
    total = prob.sum(dim=(0, 2, 3)) + onehot.sum(dim=(0, 2, 3))
    dice = 1.0 - (2.0 * inter + DICE_EPS) / (total + DICE_EPS)
    return ce + dice_weight * dice.mean()


def augment(x: torch.Tensor, y: torch.Tensor, tcfg: SegmenterTrainConfig,
            gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Random crops, horizontal flips and per-frame brightness/contrast jitter of the RGB channels."""
    b, _, h, w = x.shape
    ch, cw = min(h, tcfg.crop_height), min(w, tcfg.crop_width)
    if (ch, cw) != (h, w):
        r0 = torch.randint(0, h - ch + 1, (b,), generator=gen).tolist()
        c0 = torch.randint(0, w - cw + 1, (b,), generator=gen).tolist()
        x = torch.stack([x[i, :, r:r + ch, c:c + cw] for i, (r, c) in enumerate(zip(r0, c0))])
        y = torch.stack([y[i, r:r + ch, c:c + cw] for i, (r, c) in enumerate(zip(r0, c0))])
    if tcfg.flip:
        flip = torch.rand(b, generator=gen) < 0.5
        x = torch.where(flip[:, None, None, None], x.flip(-1), x)
        y = torch.where(flip[:, None, None], y.flip(-1), y)
    if tcfg.color_jitter > 0:
        j = tcfg.color_jitter
        gain = 1.0 + (torch.rand(b, 1, 1, 1, generator=gen) * 2 - 1) * j
        bias = (torch.rand(b, 1, 1, 1, generator=gen) * 2 - 1) * j / 2
        rgb = (x[:, :3] * gain + bias).clamp(0.0, 1.0)
        x = torch.cat([rgb, x[:, 3:]], dim=1)
    return x, y


def _batch(frames: FrameSet, index: np.ndarray, in_depth: bool) -> tuple[torch.Tensor, torch.Tensor]:
    depth = frames.depth[index].astype(np.float32) if in_depth else None
    x = network_input(frames.rgb[index], depth, frames.depth_max_m)
    return x, torch.as_tensor(frames.labels[index].astype(np.int64))


def evaluate_loss(net: MobileNetV3LRASPP, frames: FrameSet, weights: torch.Tensor,
                  tcfg: SegmenterTrainConfig) -> tuple[float, float]:
    """Mean loss and mean goal-class IoU (argmax) over ``frames``, in eval mode."""
    net.eval()
    total, n = 0.0, 0
    conf = torch.zeros(NUM_CLASSES, NUM_CLASSES, dtype=torch.int64)
    with torch.inference_mode():
        for start in range(0, len(frames), EVAL_BATCH):
            index = np.arange(start, min(len(frames), start + EVAL_BATCH))
            x, y = _batch(frames, index, net.arch.in_depth)
            x, y = x.to(weights.device), y.to(weights.device)
            logits = net(x)
            total += float(segmentation_loss(logits, y, weights, tcfg.dice_weight)) * len(index)
            n += len(index)
            pred = logits.argmax(1)
            conf += torch.bincount((y.ravel() * NUM_CLASSES + pred.ravel()).cpu(), minlength=NUM_CLASSES ** 2).view(
                NUM_CLASSES, NUM_CLASSES)
    tp = conf.diag().double()
    iou = tp / (conf.sum(0) + conf.sum(1) - tp).double().clamp(min=1)
    return total / max(n, 1), float(iou[1:].mean())


def _lr_at(step: int, total: int, warmup: int, base: float) -> float:
    if step < warmup:
        return base * (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return base * 0.5 * (1.0 + math.cos(math.pi * progress))


def write_curve(history: Sequence[EpochRow], csv_path: Path, png_path: Path) -> None:
    """The per-epoch CSV and the loss curve picture, both atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(CURVE_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in history:
        values = row.as_dict()
        writer.writerow({k: values[k] for k in CURVE_COLUMNS})
    atomic_write_text(csv_path, buf.getvalue())
    plot_curve(history, png_path)


def plot_curve(history: Sequence[EpochRow], png_path: Path) -> None:
    """Train and val loss, and the val goal mIoU, per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r.epoch for r in history]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(epochs, [r.train_loss for r in history], label="train (augmented)")
    ax[0].plot(epochs, [r.val_loss for r in history], label="val")
    ax[0].set_xlabel("epoch"); ax[0].set_ylabel("loss"); ax[0].legend(); ax[0].grid(alpha=0.3)
    ax[1].plot(epochs, [r.val_goal_miou for r in history], color="tab:green")
    ax[1].set_xlabel("epoch"); ax[1].set_ylabel("val mean IoU (goal classes)"); ax[1].grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def curve_paths(out: Path) -> tuple[Path, Path]:
    return out.with_name(out.stem + ".curve.csv"), out.with_name(out.stem + ".curve.png")


def train_segmenter(
    train: FrameSet,
    val: FrameSet,
    tcfg: SegmenterTrainConfig,
    out: Path | str,
    seed: int,
    record: TrainingRecord = TrainingRecord(),
    progress: bool = True,
) -> TrainingRecord:
    """Train to ``tcfg.epochs``, resuming from ``<out>.partial.pt`` when it matches; returns the
    record saved with the weights (``record``, the caller's provenance, with the run's fields added)."""
    out = Path(out)
    partial = out.with_name(out.name + PARTIAL_SUFFIX)
    # The device is where it runs, not what it learns: a run may resume on another one.
    settings = {"train": {k: v for k, v in asdict(tcfg).items() if k != "device"}, "seed": seed,
                "houses": list(train.houses), "frames": len(train)}
    device = torch.device(tcfg.device)
    torch.manual_seed(seed)  # the initialisation, on the CPU whatever the device
    net = untrained_network(tcfg).to(device)
    opt = torch.optim.AdamW(net.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    weights = class_weights(train.labels, tcfg.class_weight_power, tcfg.max_class_weight).to(device)
    history: list[EpochRow] = []
    start_epoch = 0
    if partial.is_file():
        state = torch.load(partial, map_location="cpu", weights_only=True)
        if state.get("settings") != settings:
            raise ValueError(f"{partial}: an unfinished run with other settings; delete it or use another --out")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        check = FieldCheck(partial, WeightsError)
        history = [EpochRow.from_dict(row, check, f"history[{i}]") for i, row in enumerate(state["history"])]
        start_epoch = int(state["epoch"])
    steps_per_epoch = math.ceil(len(train) / tcfg.batch_size)
    total_steps = steps_per_epoch * tcfg.epochs
    csv_path, png_path = curve_paths(out)
    with StopWatch() as watch:
        for epoch in range(start_epoch, tcfg.epochs):
            span = Span(watch)  # an epoch's seconds leave out stops of the process
            gen = torch.Generator().manual_seed(seed * EPOCH_SEED_STRIDE + epoch)
            order = torch.randperm(len(train), generator=gen).numpy()
            net.train()
            running, seen = 0.0, 0
            bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{tcfg.epochs}", unit="batch",
                       disable=not progress, leave=False)
            for i in bar:
                index = np.sort(order[i * tcfg.batch_size:(i + 1) * tcfg.batch_size])
                x, y = augment(*_batch(train, index, tcfg.in_depth), tcfg, gen)  # on the CPU: the generator's draws
                x, y = x.to(device), y.to(device)
                lr = _lr_at(epoch * steps_per_epoch + i, total_steps, WARMUP_EPOCHS * steps_per_epoch, tcfg.lr)
                for group in opt.param_groups:
                    group["lr"] = lr
                loss = segmentation_loss(net(x), y, weights, tcfg.dice_weight)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                running += float(loss.detach()) * len(index)
                seen += len(index)
                bar.set_postfix(loss=f"{running / seen:.3f}")
            val_loss, miou = evaluate_loss(net, val, weights, tcfg)
            history.append(EpochRow(epoch=epoch + 1, train_loss=running / seen, val_loss=val_loss,
                                    val_goal_miou=miou, seconds=span.running_s()))
            if progress:
                tqdm.write(f"epoch {epoch + 1}: train loss {running / seen:.4f}, val loss {val_loss:.4f}, "
                           f"val goal mIoU {miou:.3f} ({history[-1].seconds:.0f} s)")
            with atomic_path(partial) as tmp:
                torch.save({"settings": settings, "model": net.state_dict(), "optimizer": opt.state_dict(),
                            "history": [row.as_dict() for row in history], "epoch": epoch + 1}, tmp)
            write_curve(history, csv_path, png_path)
    record = replace(record, train=settings["train"], seed=seed, houses=tuple(settings["houses"]),
                     frames=settings["frames"], history=tuple(history), class_weights=tuple(weights.tolist()),
                     device=tcfg.device)
    save_weights(out, net.eval().cpu(), train.depth_max_m, record)
    partial.unlink(missing_ok=True)
    return record
