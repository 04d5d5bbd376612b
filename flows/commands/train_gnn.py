"""``relags train-gnn``: train the relation graph transformer on 3DSSG-format scans, export ONNX."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("train-gnn")
    def train_gnn(
        dataset: str = typer.Option(..., "--dataset", help="Dataset name recorded in model.json (e.g. 3dssg, synthetic)."),
        root: list[Path] = typer.Option(..., "--root", help="Folder at or below which 3DSSG-format scans live (relationships.json, objects.json, <scan>/labels.instances.annotated.v2.ply); repeat for several."),
        out: Path = typer.Option(..., "--out", help="Output ONNX file; its metadata goes to the .json beside it."),
        epochs: int = typer.Option(80, help="Training epochs."),
        seed: int = typer.Option(0, help="Seed of the split, augmentation, noise and initialisation."),
        encoder: str = typer.Option("minilm", help="Text encoder for class names and predicates: 'minilm', 'open_clip:ARCH:/path/weights.bin' (for features of relags preprocess / LangSplat) or a local model folder."),
        features: Path = typer.Option(None, "--features", help="A language_features folder made by relags preprocess: train for the encoder its relags_features.json names (instead of --encoder)."),
        max_rotation: float = typer.Option(math.pi / 4, help="Augmentation: random yaw within ± this (radians)."),
        train_gap: float = typer.Option(5.0, help="Unannotated pairs with OBB gap < this become 'none' training edges (default: the inference candidate gap; the reference used 0.2)."),
        holdout_root: Path = typer.Option(None, help="Optional held-out 3DSSG-format scans evaluated after training (metrics in model.json)."),
        card: Path = typer.Option(None, help="Optional MODEL_CARD.md to write from the recorded data, config and metrics."),
        threads: int = typer.Option(0, help="torch threads (0 = torch's default)."),
        processed: list[Path] = typer.Option(None, "--processed", help="Train on processed scenes instead (ours, docs/relations.md): each --root is a synthetic dataset with gt/, the --processed at the same position holds one output folder per scene (stages up to lift that are not current are run)."),
        mirror: bool = typer.Option(False, "--mirror", help="Augmentation: mirror scans in x and y (swapping left/right, front/behind); for --frame reference_view."),
        none_ratio: float = typer.Option(2.0, "--none-ratio", help="Per training graph, at most this many 'none' pairs per annotated pair, redrawn every epoch (0 = all; the reference: --train-gap 0.2 --none-ratio 0)."),
        frame: str = typer.Option("world", "--frame", help="Geometry frame the network reads: 'world' (the paper) or 'reference_view' (boxes turned to the first camera's horizontal axes; recorded in model.json)."),
    ) -> None:
        """Train the graph network (ALGORITHMS.md §5) and export it to ONNX (opset 18)."""
        import torch

        from relags.encoders import get_encoder
        from relags.graph.card import write_model_card
        from relags.graph.train import TrainConfig, save_model, train

        log = logging.getLogger("relags.train_gnn")
        logging.getLogger("relags").setLevel(logging.INFO)
        if threads:
            torch.set_num_threads(threads)
        if features is not None:
            from relags.preprocess.record import recorded_encoder

            encoder = recorded_encoder(features)
        enc = get_encoder(encoder)
        scans = _training_scans(root, processed, frame)
        cfg = TrainConfig(epochs=epochs, seed=seed, max_rotation=max_rotation, train_gap=train_gap, geometry_frame=frame, mirror=mirror, none_ratio=none_ratio)

        def show(h):
            typer.echo(f"epoch {h['epoch']:3d} {h['loss_kind']:8s} loss {h['loss']:.4f}  val R@3 {h['val_r3']:.3f}  ({h['seconds']:.1f} s)")

        res = train(scans, enc, cfg, progress=show)
        data = {"dataset": dataset, "root": ", ".join(map(str, root)), "n_scans": len(scans), "n_objects": int(sum(len(s.labels) for s in scans)), "n_relations": int(sum(len(s.relations) for s in scans)), "processed": bool(processed)}
        if processed:  # the clusters the graphs were built from depend on these (docs/hierarchy.md)
            data["hierarchy"] = hierarchy_rules()
            data["lift"] = lift_rules()
            data["boxes"] = box_rules()
        holdout = None
        if holdout_root is not None:
            save_model(res, enc, out, data, spec=encoder)  # export first, then evaluate the exported ONNX
            holdout = _holdout(holdout_root, bool(processed), frame, out, enc, cfg, data)
        meta_path = save_model(res, enc, out, data, holdout, spec=encoder)
        log.info("wrote %s and %s", out, meta_path)
        typer.echo(f"wrote {out} and {meta_path}; validation R@3 {res.val.overall.get(3, float('nan')):.3f}")
        if card is not None:
            write_model_card(meta_path, card)
            typer.echo(f"wrote {card}")


def _training_scans(roots: list[Path], processed: list[Path] | None, frame: str) -> list:
    """The 3DSSG scans of every root, or the processed scenes' graphs (``--processed``, paired by position)."""
    from relags.errors import InputError
    from relags.graph.data import read_dataset

    if processed and len(processed) != len(roots):
        raise InputError(None, f"--processed is given {len(processed)} times for {len(roots)} --root folders")
    if processed:
        return [s for r, o in zip(roots, processed) for s in processed_scans(r, o, frame)]
    return [s for r in roots for s in read_dataset(r)]


def _holdout(root: Path, processed: bool, frame: str, out: Path, enc, cfg, data: dict):
    """Predicate recall of the exported model on held-out scans (``data['holdout']`` describes them)."""
    from relags.graph.data import read_dataset
    from relags.graph.predict import GraphModel
    from relags.graph.train import class_embeddings, evaluate, evaluation_graphs
    from relags.graph.vocab import predicate_embeddings

    hs = processed_scans(root, root.parent / (root.name + "_out"), frame) if processed else read_dataset(root)
    graphs = evaluation_graphs(hs, class_embeddings(hs, enc), cfg.train_gap, cfg.feature_noise, cfg.seed + 1)
    data["holdout"] = {"root": str(root), "n_scans": len(hs), "n_relations": int(sum(len(s.relations) for s in hs))}
    return evaluate(GraphModel.load(out).predict, graphs, predicate_embeddings(enc))


def lift_rules() -> dict:
    """The default config's lifting rule that decides the processed scenes' node features."""
    from relags.config import RunConfig

    lift = RunConfig().lift
    return {"view_weight": lift.view_weight, "rofa_center": lift.rofa_center, "rofa_scope": lift.rofa_scope}


def box_rules() -> dict:
    """The default config's box rule that decides the processed scenes' node boxes (docs/relations.md)."""
    from relags.config import RunConfig

    return {"box_opacity": RunConfig().graph.box_opacity}


def hierarchy_rules() -> dict:
    """The default config's hierarchy rules that decide which clusters processed scenes have."""
    from relags.config import RunConfig

    h = RunConfig().hierarchy
    return {"trace": h.trace, "blind_share": h.blind_share, "blind_split_opacity": h.blind_split_opacity, "blind_nearest": h.blind_nearest,
            "blind_min_share": h.blind_min_share, "unlabelled_share": h.unlabelled_share,
            "unlabelled_max_ratio": h.unlabelled_max_ratio, "detached_share": h.detached_share,
            "detached_max_ratio": h.detached_max_ratio,
            "mask_split": h.mask_split, "merge_veto": h.merge_veto, "floater_opacity": h.floater_opacity,
            "bridge_gap": h.bridge_gap}


def processed_scans(root: Path, outputs: Path, frame: str) -> list:
    """Training graphs of every scene of a synthetic dataset, from its processed outputs."""
    from relags.config import RunConfig
    from relags.synth import synthetic as S
    from relags.graph.processed import processed_scan
    from relags.pipeline import make_context, run_stage

    scans, stages = [], ("load", "prune", "hierarchy", "lift")
    for ref in S.list_scenes(root):
        ctx = make_context(S.load_inputs(ref), RunConfig(), outputs / ref.name, stages=stages)
        for name in stages:
            run_stage(ctx, name)
        scans.append(processed_scan(f"{root.name}:{ref.name}", root / ref.name / "gt", ctx, frame))
    return scans
