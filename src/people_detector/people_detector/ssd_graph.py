"""Text graph (.pbtxt) that lets `cv2.dnn` run a TF Object Detection API SSD frozen graph. No ROS imports.

`cv2.dnn.readNetFromTensorflow(pb)` alone cannot import the SSD graphs of the TF Object Detection
API: their pre-processing runs a `while` loop, the anchors come from a subgraph of shape arithmetic
and the post-processing is a TensorArray NMS loop. OpenCV runs these models when a text graph is
given next to the binary one (the weights stay in the .pb): the feature extractor and the box
predictors as they are, one `PriorBox` layer per predictor that makes the anchors of the
model's `ssd_anchor_generator`, and one `DetectionOutput` layer that decodes the centre-size box
encodings and runs NMS. `ssd_text_graph` derives that text from `cv2.dnn.writeTextGraph`'s dump
of the frozen graph; it is a pure function of its inputs (same text in, same text out).

The input normalisation of the dropped pre-processor, pixel * 2/255 - 1, is done by
`cv2.dnn.blobFromImage` (see `INPUT_SCALE`, `INPUT_MEAN`).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Iterable, Sequence

INPUT_NODE = "image_tensor"
INPUT_SCALE = 1.0 / 127.5  # Preprocessor/mul (2/255) and Preprocessor/sub (1) of the TF graph
INPUT_MEAN = 127.5
OUTPUT_NODE = "detection_out"
DROPPED_PREFIXES = ("Preprocessor/", "MultipleGridAnchorGenerator/", "Postprocessor/", "Concatenate/")
# Operations the feature extractor and the box predictors are made of; everything else in the
# dump (shape arithmetic, reshapes, loops) belongs to the parts that the new layers replace.
KEPT_OPS = frozenset({"Placeholder", "Conv2D", "DepthwiseConv2dNative", "BiasAdd", "FusedBatchNorm",
                      "FusedBatchNormV3", "Relu", "Relu6", "Add", "AddV2", "Mul", "Sub", "ConcatV2",
                      "MaxPool", "AvgPool", "Pad"})
LOCATION_VARIANCES = (0.1, 0.1, 0.2, 0.2)  # 1 / the box coder's scales (10, 10, 5, 5): y, x, h, w alike


class GraphError(ValueError):
    """A text graph that is not a TF Object Detection API SSD graph of the expected shape."""


@dataclass(frozen=True)
class AnchorSpec:
    """The model's `ssd_anchor_generator` (TF Object Detection API): anchor sizes as fractions of the
    training input's side, `training_size_px` (its `fixed_shape_resizer`, 300 x 300)."""

    training_size_px: int = 300
    num_layers: int = 6
    min_scale: float = 0.2
    max_scale: float = 0.95
    aspect_ratios: tuple[float, ...] = (1.0, 2.0, 0.5, 3.0, 0.3333)
    reduce_boxes_in_lowest_layer: bool = True
    lowest_layer_scale: float = 0.1

    def scales(self) -> list[float]:
        """Scale of each layer, linear from min_scale to max_scale, and 1.0 after the last one."""
        step = (self.max_scale - self.min_scale) / (self.num_layers - 1)
        return [self.min_scale + step * i for i in range(self.num_layers)] + [1.0]

    def layer_boxes(self, layer: int) -> list[tuple[float, float]]:
        """(width, height) of the anchors of one grid cell of `layer`, in the generator's order."""
        scales = self.scales()
        if layer == 0 and self.reduce_boxes_in_lowest_layer:
            specs = [(self.lowest_layer_scale, 1.0), (self.min_scale, 2.0), (self.min_scale, 0.5)]
        else:
            specs = [(scales[layer], ratio) for ratio in self.aspect_ratios]
            specs.append((math.sqrt(scales[layer] * scales[layer + 1]), 1.0))
        return [(scale * math.sqrt(ratio), scale / math.sqrt(ratio)) for scale, ratio in specs]


@dataclass(frozen=True)
class GraphSettings:
    """What the generated graph bakes in: the anchors and the DetectionOutput settings. The input
    size is not among them: the same graph runs at any input size."""

    score_threshold: float = 0.5
    nms_iou_threshold: float = 0.6
    max_detections: int = 100
    num_classes: int = 1  # without the background
    anchors: AnchorSpec = field(default_factory=AnchorSpec)


@dataclass
class _Node:
    name: str
    op: str
    inputs: list[str]
    attrs: list[str]  # the node's `attr { ... }` blocks, as text lines


def ssd_text_graph(dump: str, settings: GraphSettings) -> str:
    """The text graph for `cv2.dnn.readNetFromTensorflow(pb, text)` from `writeTextGraph(pb)`'s `dump`.

    Keeps the feature extractor and the `BoxPredictor_<i>` convolutions, feeds the first
    convolution from the input placeholder, and adds per layer the flattened class and box outputs
    and a PriorBox, then their concatenations, a sigmoid on the class scores and DetectionOutput.
    Raises GraphError when the dump lacks the input or a box predictor.
    """
    nodes = _parse(dump)
    by_name = {n.name: n for n in nodes}
    if by_name.get(INPUT_NODE, _Node("", "", [], [])).op != "Placeholder":
        raise GraphError(f"no '{INPUT_NODE}' placeholder")
    layers = settings.anchors.num_layers
    heads = [f"BoxPredictor_{i}/{part}/BiasAdd" for i in range(layers)
             for part in ("ClassPredictor", "BoxEncodingPredictor")]
    missing = [h for h in heads if h not in by_name]
    if missing:
        raise GraphError(f"no box predictor output '{missing[0]}' (not an SSD graph with {layers} layers)")
    identities = {n.name: n.inputs[0] for n in nodes if n.op in ("Identity", "IdentityN")}
    dropped = {n.name for n in nodes if n.name.startswith(DROPPED_PREFIXES)}
    kept = []
    for node in nodes:
        if node.name in dropped or node.op not in KEPT_OPS:
            continue
        inputs = [_resolve(i, identities) for i in node.inputs]
        inputs = [INPUT_NODE if i.split(":")[0] in dropped else i for i in inputs]
        attrs = list(node.attrs)
        if re.fullmatch(r"BoxPredictor_\d+/BoxEncodingPredictor/Conv2D", node.name):
            attrs += _attr("loc_pred_transposed", True)  # TF encodes (y, x, h, w), Caffe (x, y, w, h)
        kept.append(_Node(node.name, node.op, inputs, attrs))
    kept += _head(settings)
    return _serialise(_reachable(kept, OUTPUT_NODE))


def prior_box_sizes_px(anchors: AnchorSpec, layer: int) -> tuple[list[float], list[float]]:
    """Widths and heights (input pixels) that the PriorBox of `layer` gets: the anchor generator's
    fractions of the training input's side.

    In pixels, not as fractions of the actual input: a box predictor learned its anchors' pixel
    sizes at its layer's stride, so an input larger than the training size keeps the anchors of
    the training size (and finds people who are smaller in the frame); the PriorBox places them on
    the layer's actual grid.
    """
    side = anchors.training_size_px
    boxes = anchors.layer_boxes(layer)
    return [w * side for w, _ in boxes], [h * side for _, h in boxes]


def _head(settings: GraphSettings) -> list[_Node]:
    layers = range(settings.anchors.num_layers)
    nodes = [_Node("concat/axis_flatten", "Const", [], _attr("value", [-1])),
             _Node("ClassPredictor/concat3d/shape", "Const", [], _attr("value", [0, -1, settings.num_classes + 1]))]
    for part in ("ClassPredictor", "BoxEncodingPredictor"):
        flats = []
        for i in layers:
            source = f"BoxPredictor_{i}/{part}/BiasAdd"
            flats.append(source + "/Flatten")
            nodes.append(_Node(flats[-1], "Flatten", [source], []))
        nodes.append(_Node(f"{part}/concat", "ConcatV2", [*flats, "concat/axis_flatten"], []))
    priors = []
    for i in layers:
        widths, heights = prior_box_sizes_px(settings.anchors, i)
        priors.append(f"PriorBox_{i}")
        nodes.append(_Node(priors[-1], "PriorBox", [f"BoxPredictor_{i}/BoxEncodingPredictor/BiasAdd", INPUT_NODE],
                           _attr("clip", False) + _attr("flip", False) + _attr("height", heights)
                           + _attr("variance", list(LOCATION_VARIANCES)) + _attr("width", widths)))
    nodes += [
        _Node("PriorBox/concat", "ConcatV2", [*priors, "concat/axis_flatten"], []),
        _Node("ClassPredictor/concat3d", "Reshape", ["ClassPredictor/concat", "ClassPredictor/concat3d/shape"], []),
        _Node("ClassPredictor/concat/sigmoid", "Sigmoid", ["ClassPredictor/concat3d"], []),
        _Node("ClassPredictor/concat/sigmoid/Flatten", "Flatten", ["ClassPredictor/concat/sigmoid"], []),
        _Node(OUTPUT_NODE, "DetectionOutput",
              ["BoxEncodingPredictor/concat", "ClassPredictor/concat/sigmoid/Flatten", "PriorBox/concat"],
              _attr("background_label_id", 0) + _attr("code_type", "CENTER_SIZE")
              + _attr("confidence_threshold", float(settings.score_threshold))
              + _attr("keep_top_k", settings.max_detections)
              + _attr("nms_threshold", float(settings.nms_iou_threshold))
              + _attr("num_classes", settings.num_classes + 1) + _attr("share_location", True)
              + _attr("top_k", settings.max_detections)),
    ]
    return nodes


def _resolve(name: str, identities: dict[str, str]) -> str:
    while name in identities:
        name = identities[name]
    return name


def _reachable(nodes: list[_Node], output: str) -> list[_Node]:
    """The nodes `output` depends on, in their original order."""
    by_name = {n.name: n for n in nodes}
    needed, todo = set(), [output]
    while todo:
        name = todo.pop().split(":")[0]
        if name in needed or name not in by_name:
            continue  # a name not in the text graph is a constant that the importer takes from the .pb
        needed.add(name)
        todo.extend(by_name[name].inputs)
    return [n for n in nodes if n.name in needed]


def _parse(dump: str) -> list[_Node]:
    """Nodes of a text GraphDef as `cv2.dnn.writeTextGraph` writes it (two-space indents, one field a line)."""
    nodes: list[_Node] = []
    current = None
    for line in dump.splitlines():
        if line == "node {":
            current = _Node("", "", [], [])
        elif line == "}" and current is not None:
            nodes.append(current)
            current = None
        elif current is not None:
            if line.startswith("  name: "):
                current.name = _unquote(line[8:])
            elif line.startswith("  op: "):
                current.op = _unquote(line[6:])
            elif line.startswith("  input: "):
                current.inputs.append(_unquote(line[9:]))
            else:
                current.attrs.append(line)
    if current is not None or not nodes:
        raise GraphError("not a text graph (no complete 'node { ... }' blocks)")
    return nodes


def _unquote(text: str) -> str:
    return text.strip().strip('"')


def _attr(key: str, value: bool | int | float | str | Sequence[float]) -> list[str]:
    """An `attr { key value { ... } }` block as text lines."""
    if isinstance(value, bool):
        body = [f"b: {'true' if value else 'false'}"]
    elif isinstance(value, int):
        body = [f"i: {value}"]
    elif isinstance(value, float):
        body = [f"f: {value!r}"]
    elif isinstance(value, str):
        body = [f's: "{value}"']
    else:
        body = _tensor(list(value))
    return ["  attr {", f'    key: "{key}"', "    value {", *("      " + b for b in body), "    }", "  }"]


def _tensor(values: list) -> list[str]:
    ints = all(isinstance(v, int) for v in values)
    dtype, field_name = ("DT_INT32", "int_val") if ints else ("DT_FLOAT", "float_val")
    return ["tensor {", f"  dtype: {dtype}", "  tensor_shape {", "    dim {", f"      size: {len(values)}",
            "    }", "  }", *(f"  {field_name}: {v if ints else float(v)!r}" for v in values), "}"]


def _serialise(nodes: Iterable[_Node]) -> str:
    lines = []
    for node in nodes:
        lines += ["node {", f'  name: "{node.name}"', f'  op: "{node.op}"',
                  *(f'  input: "{i}"' for i in node.inputs), *node.attrs, "}"]
    return "\n".join(lines) + "\n"
