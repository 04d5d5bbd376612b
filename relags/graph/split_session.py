"""An onnxruntime graph cut at its scatter reductions, which run in torch: reproducible on any thread count.

onnxruntime's CPU kernels for ``ScatterND`` and ``ScatterElements`` with a reduction split the
updates over the intra-op threads without ordering or locking (onnxruntime issues #18048, #23396):
with more than one thread, the network's sums over a node's incoming edges change from run to run.
:class:`SplitSession` runs the graph as consecutive sub-graphs cut at those nodes. Every sub-graph
runs in onnxruntime on as many threads as asked (its matrix products and row-wise ops give the
same bytes on any thread count); every scatter runs in torch, whose ``index_add_`` adds the
updates in their order (the same floats as a sequential loop) and whose ``amax`` is exact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SCATTERS = ("ScatterND", "ScatterElements")


def _reduction(node) -> str:
    for a in node.attribute:
        if a.name == "reduction":
            return a.s.decode()
    return "none"


def scatter_nodes(model) -> list[int]:
    """Indices of the nodes of ``model`` (an ``onnx.ModelProto``) that scatter with a reduction."""
    return [i for i, n in enumerate(model.graph.node) if n.op_type in SCATTERS and _reduction(n) != "none"]


def _subgraph(model, nodes, needed_later: set[str], types: dict[str, int], k: int):
    """A model of ``nodes`` whose inputs are the tensors they read from outside and whose outputs
    are those of their tensors in ``needed_later``."""
    from onnx import helper

    inits = {i.name: i for i in model.graph.initializer}
    produced = {o for n in nodes for o in n.output}
    read = [t for n in nodes for t in n.input if t and t not in produced]
    ins = list(dict.fromkeys(t for t in read if t not in inits))
    outs = [t for t in dict.fromkeys(o for n in nodes for o in n.output) if t in needed_later]
    graph = helper.make_graph(
        list(nodes),
        f"part{k}",
        [helper.make_tensor_value_info(t, types[t], None) for t in ins],
        [helper.make_tensor_value_info(t, types[t], None) for t in outs],
        [inits[t] for t in dict.fromkeys(read) if t in inits],
    )
    sub = helper.make_model(graph, opset_imports=model.opset_import, ir_version=model.ir_version)
    return sub.SerializeToString(), ins, outs


def _types(model) -> dict[str, int]:
    """Element type of every tensor of ``model`` (inputs, outputs, initializers, inferred values)."""
    from onnx import shape_inference

    inferred = shape_inference.infer_shapes(model)
    g = inferred.graph
    types = {v.name: v.type.tensor_type.elem_type for v in list(g.input) + list(g.output) + list(g.value_info)}
    types.update({i.name: i.data_type for i in g.initializer})
    return types


class SplitSession:
    """Run an ONNX model like ``InferenceSession.run``, its scatter reductions in torch.

    Args:
        path: the ``.onnx`` file.
        make_session: ``make_session(model_bytes) -> onnxruntime.InferenceSession`` (threads and
            options are the caller's).
    """

    def __init__(self, path: str | Path, make_session):
        import onnx

        model = onnx.load(str(path))
        self.inputs = [i.name for i in model.graph.input]
        self.outputs = [o.name for o in model.graph.output]
        nodes = list(model.graph.node)
        cuts = scatter_nodes(model)
        for i in cuts:
            _check(nodes[i])
        types = _types(model)
        bounds = [-1, *cuts, len(nodes)]
        self.steps = []  # ("onnx", session, inputs, outputs) or ("scatter", node)
        for k in range(len(bounds) - 1):
            part = nodes[bounds[k] + 1 : bounds[k + 1]]
            later = {t for n in nodes[bounds[k + 1] :] for t in n.input} | set(self.outputs)
            if part:
                blob, ins, outs = _subgraph(model, part, later, types, k)
                self.steps.append(("onnx", make_session(blob), ins, outs))
            if k < len(cuts):
                self.steps.append(("scatter", nodes[cuts[k]]))
        self._inits = {i.name: i for i in model.graph.initializer}
        # after step k, only what a later step reads (or the graph returns) stays in memory
        reads = [set(st[2]) if st[0] == "onnx" else set(st[1].input) for st in self.steps]
        self._keep = [set().union(*reads[k + 1 :], self.outputs) for k in range(len(self.steps))]

    def run(self, output_names, feeds: dict) -> list[np.ndarray]:
        """Like ``InferenceSession.run`` (``output_names`` None = every graph output)."""
        env = dict(feeds)
        for step, keep in zip(self.steps, self._keep):
            if step[0] == "onnx":
                _, sess, ins, outs = step
                env.update(zip(outs, sess.run(outs, {t: env[t] for t in ins})))
            else:
                node = step[1]
                env[node.output[0]] = _scatter(node, *(self._value(env, t) for t in node.input))
            env = {t: v for t, v in env.items() if t in keep}
        return [env[t] for t in (output_names or self.outputs)]

    def _value(self, env: dict, name: str) -> np.ndarray:
        if name in env:
            return env[name]
        from onnx import numpy_helper

        return numpy_helper.to_array(self._inits[name])


def _check(node) -> None:
    """Raise NotImplementedError for a scatter this module does not run (see :func:`_scatter`)."""
    axis = next((a.i for a in node.attribute if a.name == "axis"), 0)
    red = _reduction(node)
    if (node.op_type == "ScatterND" and red != "add") or (node.op_type == "ScatterElements" and (axis != 0 or red != "max")):
        raise NotImplementedError(f"{node.op_type} on axis {axis} with reduction {red!r}")


def _scatter(node, data: np.ndarray, indices: np.ndarray, updates: np.ndarray) -> np.ndarray:
    """One ``ScatterND`` (last index dimension 1, reduction add: ``index_add_``, the updates added
    in their order) or ``ScatterElements`` (axis 0, reduction max: exact in any order), in torch."""
    import torch

    red = _reduction(node)
    out = torch.from_numpy(np.array(data, copy=True))
    upd = torch.from_numpy(np.ascontiguousarray(updates))
    if node.op_type == "ScatterND":
        if indices.shape[-1] != 1 or red != "add":
            raise NotImplementedError(f"ScatterND with {indices.shape[-1]}-d indices, reduction {red!r}")
        idx = torch.from_numpy(np.ascontiguousarray(indices.reshape(-1), np.int64))
        flat = upd.reshape(idx.shape[0], -1)
        return out.reshape(out.shape[0], -1).index_add_(0, idx, flat).reshape(out.shape).numpy()
    axis = next((a.i for a in node.attribute if a.name == "axis"), 0)
    if axis != 0 or red != "max":
        raise NotImplementedError(f"ScatterElements on axis {axis}, reduction {red!r}")
    idx = torch.from_numpy(np.ascontiguousarray(indices, np.int64))
    return out.scatter_reduce_(0, idx, upd, reduce="amax", include_self=True).numpy()
