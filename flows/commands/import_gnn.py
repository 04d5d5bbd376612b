"""``relags import-gnn``: convert the authors' GNN checkpoint to ONNX + model.json."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("import-gnn")
    def import_gnn(
        checkpoint: Path = typer.Argument(..., help="The authors' checkpoint, e.g. graph_transformer_512_80.pth."),
        out: Path = typer.Option(..., "--out", help="Output ONNX file; its model.json goes beside it (same stem)."),
        node_encoder: str = typer.Option(
            "open_clip:ViT-L-14-336-quickgelu", help="Encoder of the node features it was trained on (recorded)."
        ),
        predicate_encoder: str = typer.Option(
            "jina-embeddings-v3:text-matching:512", help="Predicate encoder (family) its output space belongs to."
        ),
    ) -> None:
        """Map a SceneGraphEdgeNet checkpoint onto our implementation and export it (ALGORITHMS.md §5).

        Use it with --set graph.model=OUT --set encoder.predicate=jina:/path/to/jina-embeddings-v3.
        """
        from relags.graph.importer import import_checkpoint

        meta = import_checkpoint(checkpoint, out, node_encoder=node_encoder, predicate_encoder=predicate_encoder)
        typer.echo(f"wrote {out} and {meta}")
