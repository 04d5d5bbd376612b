"""The model card names the encoder spec that ``relags train-gnn`` recorded (``encoder.predicate=auto`` loads it)
and the hierarchy rules its processed training scenes were built with."""

import json

from relags.graph.card import render_model_card
from relags.graph.predict import SHIPPED_MODEL


def test_the_card_names_a_recorded_encoder_spec_and_only_then():
    meta = json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())
    assert "Encoder spec" not in render_model_card(meta)  # the shipped MiniLM model records none
    meta["predicate_encoder_spec"] = "open_clip:ViT-B-16:/m/open_clip_pytorch_model.bin"
    assert "- Encoder spec (loaded by `encoder.predicate=auto`): `open_clip:ViT-B-16:/m/open_clip_pytorch_model.bin`." in render_model_card(meta)


def test_the_card_names_the_hierarchy_rules_of_its_processed_training_scenes():
    from flows.commands.train_gnn import hierarchy_rules
    from relags.config import RunConfig

    meta = json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())
    meta["training"]["data"].pop("hierarchy", None)
    assert "Hierarchy of those scenes" not in render_model_card(meta)
    rules = hierarchy_rules()
    h = RunConfig().hierarchy
    assert rules == {"trace": h.trace, "blind_share": h.blind_share, "blind_split_opacity": h.blind_split_opacity,
                     "blind_nearest": h.blind_nearest, "blind_min_share": h.blind_min_share, "unlabelled_share": h.unlabelled_share,
                     "unlabelled_max_ratio": h.unlabelled_max_ratio, "detached_share": h.detached_share,
                     "detached_max_ratio": h.detached_max_ratio, "mask_split": h.mask_split, "merge_veto": h.merge_veto,
                     "floater_opacity": h.floater_opacity, "bridge_gap": h.bridge_gap}
    meta["training"]["data"]["hierarchy"] = rules
    line = (f"- Hierarchy of those scenes: `hierarchy.trace={rules['trace']}`, `hierarchy.blind_share={rules['blind_share']}`, "
            f"`hierarchy.blind_split_opacity={rules['blind_split_opacity']}`, `hierarchy.blind_nearest={rules['blind_nearest']}`, "
            f"`hierarchy.blind_min_share={rules['blind_min_share']}`, `hierarchy.unlabelled_share={rules['unlabelled_share']}`, "
            f"`hierarchy.unlabelled_max_ratio={rules['unlabelled_max_ratio']}`, `hierarchy.detached_share={rules['detached_share']}`, "
            f"`hierarchy.detached_max_ratio={rules['detached_max_ratio']}`, "
            f"`hierarchy.mask_split={rules['mask_split']}`, `hierarchy.merge_veto={rules['merge_veto']}`, "
            f"`hierarchy.floater_opacity={rules['floater_opacity']}`, `hierarchy.bridge_gap={rules['bridge_gap']}`")
    assert line in render_model_card(meta)


def test_the_card_names_the_lifting_rule_of_its_processed_training_scenes():
    from flows.commands.train_gnn import lift_rules
    from relags.config import RunConfig

    meta = json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())
    lift = RunConfig().lift
    assert lift_rules() == {"view_weight": lift.view_weight, "rofa_center": lift.rofa_center, "rofa_scope": lift.rofa_scope}
    # the shipped model was trained on features lifted with the paper's visible-share weights and
    # ROFA; its model.json predates the scope setting, which was the paper's per-view verdict then
    assert meta["training"]["data"]["lift"] == {"view_weight": "visible", "rofa_center": "mean"}
    paper = "lifted with `lift.view_weight=visible`, `lift.rofa_center=mean`, `lift.rofa_scope=view`"
    assert f"- Node features of those scenes {paper} (docs/hierarchy.md)." in render_model_card(meta)
    meta["training"]["data"].pop("lift")
    assert f"{paper} (models from before that setting record none" in render_model_card(meta)
    meta["training"]["data"]["lift"] = lift_rules()
    ours = ", ".join(f"`lift.{k}={v}`" for k, v in lift_rules().items())
    assert f"lifted with {ours} (docs" in render_model_card(meta)


def test_the_card_names_the_box_rule_of_its_processed_training_scenes():
    from flows.commands.train_gnn import box_rules
    from relags.config import RunConfig

    meta = json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())
    assert box_rules() == {"box_opacity": RunConfig().graph.box_opacity}
    # the shipped model was trained on boxes fitted to every member of a cluster, floaters included
    assert meta["training"]["data"]["boxes"] == {"box_opacity": 0.0}
    assert "- Node boxes of those scenes fitted with `graph.box_opacity=0.0` (docs/relations.md)." in render_model_card(meta)
    meta["training"]["data"].pop("boxes")
    assert "Node boxes of those scenes" not in render_model_card(meta)
