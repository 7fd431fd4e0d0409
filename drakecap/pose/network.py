"""A TFLite graph run as a Torch module.

The BlazePose networks are plain convolutional graphs (MobileNet-style blocks,
bilinear up-sampling, a few reshapes), so one executor that maps each TFLite
operator onto its Torch equivalent is shorter and easier to check than a
hand-written copy of each architecture, and it is exact by construction:
the oracle test compares it with the TFLite runtime operator for operator.

Images flow through in NCHW (Torch's layout); inputs and outputs keep TFLite's
NHWC so that the module has the same signature as the .tflite file.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

# Where oneDNN is built into Torch, 1x1 convolutions on the CPU are sent to it directly (_conv).
_ONEDNN = torch.backends.mkldnn.is_available()

# TFLite's NHWC axis -> our NCHW axis, for operators that name an axis of an image.
_NHWC_TO_NCHW_AXIS = {0: 0, 1: 2, 2: 3, 3: 1}

# In place: each applies to an operator's own fresh output, and a second full-size tensor
# per operator costs as much as the activation itself.
_ACTIVATIONS = {
    "none": lambda x: x,
    "relu": F.relu_,
    "relu6": lambda x: F.hardtanh_(x, 0.0, 6.0),
    "relu_n1_to_1": lambda x: F.hardtanh_(x, -1.0, 1.0),
    "tanh": torch.tanh_,
}


def _same_padding(size: int, kernel: int, stride: int, dilation: int) -> tuple[int, int]:
    """TFLite's SAME padding: the extra pixel, when odd, goes after."""
    out = -(-size // stride)
    total = max((out - 1) * stride + (kernel - 1) * dilation + 1 - size, 0)
    return total // 2, total - total // 2


class TFLiteNet(nn.Module):
    """Runs `graph` (a tflite_file.Graph, or its saved dict) in Torch.

    forward(image) with image (B, H, W, C) float32 returns the graph outputs
    named in `outputs` (all by default), each in TFLite's layout.
    Operators that do not lead to a requested output are dropped.
    """

    def __init__(self, graph: dict, outputs: list[str] | None = None):
        super().__init__()
        names = graph["names"]
        wanted = [t for t in graph["outputs"] if outputs is None or names[t] in outputs]
        if outputs is not None and len(wanted) != len(outputs):
            raise ValueError(f"unknown outputs {outputs}; the graph has "
                             f"{[names[t] for t in graph['outputs']]}")
        self.output_ids = wanted
        self.input_id = graph["inputs"][0]
        self.shapes = graph["shapes"]
        self.operators = _fold_zero_pads(_live_operators(graph["operators"], wanted), graph["constants"], wanted)
        self.steps = []
        for index, op in enumerate(self.operators):
            self.steps.append(self._prepare(index, op, graph["constants"]))

    def _prepare(self, index: int, op: dict, constants: dict):
        """Turns one operator into (kind, parameters); weights become buffers."""
        kind, options = op["type"], op["options"]
        inputs = op["inputs"]

        def buffer(name, value):
            self.register_buffer(f"op{index}_{name}", torch.as_tensor(value).float().contiguous().clone())
            return f"op{index}_{name}"

        if kind in ("CONV_2D", "DEPTHWISE_CONV_2D"):
            weight = torch.as_tensor(constants[inputs[1]])
            if kind == "CONV_2D":
                weight = weight.permute(0, 3, 1, 2)            # OHWI -> OIHW
                groups = 1
            else:
                weight = weight.permute(3, 0, 1, 2)            # 1HW(C*m) -> (C*m)1HW
                groups = self.shapes[inputs[0]][3]
            _, height, width, _ = self.shapes[inputs[0]]
            kh, kw = weight.shape[2], weight.shape[3]
            if options["padding"] == "same":
                top, bottom = _same_padding(height, kh, options["stride_h"], options["dilation_h"])
                left, right = _same_padding(width, kw, options["stride_w"], options["dilation_w"])
            else:
                left, right, top, bottom = op.get("pre_pad", (0, 0, 0, 0))
            bias = constants[inputs[2]] if len(inputs) > 2 and inputs[2] >= 0 else None
            return kind, dict(
                weight=buffer("weight", weight), bias=None if bias is None else buffer("bias", bias),
                pad=(left, right, top, bottom), groups=groups, pointwise=(kh, kw) == (1, 1),
                stride=(options["stride_h"], options["stride_w"]),
                dilation=(options["dilation_h"], options["dilation_w"]),
                activation=options["activation"])
        if kind in ("ADD", "MUL"):
            operands = [buffer(f"c{i}", _to_nchw(constants[t])) if t in constants else t
                        for i, t in enumerate(inputs)]
            return kind, dict(operands=operands, activation=options["activation"])
        if kind == "PAD":
            pads = constants[inputs[1]]                        # (4, 2) in NHWC order
            return kind, dict(pad=(int(pads[2, 0]), int(pads[2, 1]), int(pads[1, 0]), int(pads[1, 1]),
                                   int(pads[3, 0]), int(pads[3, 1])))
        if kind == "RESIZE_BILINEAR":
            if options["align_corners"] or not options["half_pixel_centers"]:
                raise ValueError("only half-pixel-centre bilinear resizing is supported")
            height, width = (int(v) for v in constants[inputs[1]])
            return kind, dict(size=(height, width))
        if kind == "MAX_POOL_2D":
            if options["padding"] != "valid":
                raise ValueError("only VALID max pooling is supported")
            return kind, dict(kernel=(options["filter_h"], options["filter_w"]),
                              stride=(options["stride_h"], options["stride_w"]),
                              activation=options["activation"])
        if kind == "DEPTH_TO_SPACE":
            return kind, dict(block=options["block_size"])
        if kind == "RESHAPE":
            return kind, dict(shape=self.shapes[op["outputs"][0]])
        if kind == "CONCATENATION":
            return kind, dict(axis=options["axis"], activation=options["activation"])
        if kind == "LOGISTIC":
            return kind, {}
        raise ValueError(f"TFLite operator {kind} is not supported")

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        values = {self.input_id: image.permute(0, 3, 1, 2)}
        for op, (kind, p) in zip(self.operators, self.steps):
            x = values.get(op["inputs"][0])
            if kind in ("CONV_2D", "DEPTHWISE_CONV_2D"):
                left, right, top, bottom = p["pad"]
                if left == right and top == bottom:
                    padding = (top, left)
                else:
                    x, padding = F.pad(x, p["pad"]), 0
                bias = None if p["bias"] is None else getattr(self, p["bias"])
                y = _conv(x, getattr(self, p["weight"]), bias, p["stride"], padding, p["dilation"], p["groups"],
                          p["pointwise"], p["activation"])
            elif kind in ("ADD", "MUL"):
                a, b = (getattr(self, o) if isinstance(o, str) else values[o] for o in p["operands"])
                y = _ACTIVATIONS[p["activation"]](a + b if kind == "ADD" else a * b)
            elif kind == "PAD":
                y = F.pad(x, p["pad"])
            elif kind == "RESIZE_BILINEAR":
                y = F.interpolate(x, size=p["size"], mode="bilinear", align_corners=False)
            elif kind == "MAX_POOL_2D":
                y = _ACTIVATIONS[p["activation"]](F.max_pool2d(x, p["kernel"], p["stride"]))
            elif kind == "DEPTH_TO_SPACE":
                r = p["block"]
                n, c, h, w = x.shape
                y = (x.reshape(n, r, r, c // (r * r), h, w).permute(0, 3, 4, 1, 5, 2)
                     .reshape(n, c // (r * r), h * r, w * r))
            elif kind == "RESHAPE":
                if x.dim() == 4:
                    x = x.permute(0, 2, 3, 1)
                y = x.reshape(x.shape[0], *p["shape"][1:])
            elif kind == "CONCATENATION":
                parts = [values[t] for t in op["inputs"]]
                axis = _NHWC_TO_NCHW_AXIS[p["axis"]] if parts[0].dim() == 4 else p["axis"]
                y = _ACTIVATIONS[p["activation"]](torch.cat(parts, dim=axis))
            else:                                              # LOGISTIC
                y = torch.sigmoid(x)
            values[op["outputs"][0]] = y
        return tuple(values[t].permute(0, 2, 3, 1) if values[t].dim() == 4 else values[t]
                     for t in self.output_ids)


def _conv(x, weight, bias, stride, padding, dilation, groups, pointwise: bool, activation: str):
    """A convolution and its activation. A 1x1 convolution on the CPU goes to oneDNN directly:
    on one thread Torch's dispatch sends it to its unblocked im2col kernel, which runs it
    1.5-2x slower (measured, each network before and after in the same run: the landmark
    network 13-18 % faster a call, the detector 16-21 %; the same answers to float32 rounding)."""
    if pointwise and x.device.type == "cpu" and _ONEDNN:
        padding = list(padding) if isinstance(padding, tuple) else [padding, padding]
        y = torch.ops.aten.mkldnn_convolution(x, weight, bias, padding, list(stride), list(dilation), groups)
    else:
        y = F.conv2d(x, weight, bias, stride, padding, dilation, groups)
    return _ACTIVATIONS[activation](y)


def _to_nchw(array):
    tensor = torch.as_tensor(array)
    return tensor.permute(0, 3, 1, 2) if tensor.dim() == 4 else tensor


def _fold_zero_pads(operators: list[dict], constants: dict, outputs: list[int]) -> list[dict]:
    """The operators with each spatial PAD that feeds only VALID convolutions made their own
    zero padding: the padded copy of the feature map is then never written (measured: the
    five pads of the landmark network took about a tenth of its time on one thread)."""
    users: dict[int, list[int]] = {}
    for k, op in enumerate(operators):
        for t in op["inputs"]:
            users.setdefault(t, []).append(k)
    operators = [dict(op) for op in operators]
    dropped = set()
    for k, op in enumerate(operators):
        if op["type"] != "PAD" or op["outputs"][0] in outputs:
            continue
        pads = constants[op["inputs"][1]]                      # (4, 2) in NHWC order
        consumers = [operators[c] for c in users.get(op["outputs"][0], [])]
        if (pads[0].any() or pads[3].any() or not consumers
                or any(c["type"] not in ("CONV_2D", "DEPTHWISE_CONV_2D") or c["options"]["padding"] != "valid"
                       or c["inputs"][0] != op["outputs"][0] or "pre_pad" in c for c in consumers)):
            continue
        for c in consumers:
            c["inputs"] = [op["inputs"][0], *c["inputs"][1:]]
            c["pre_pad"] = (int(pads[2, 0]), int(pads[2, 1]), int(pads[1, 0]), int(pads[1, 1]))
        dropped.add(k)
    return [op for k, op in enumerate(operators) if k not in dropped]


def _live_operators(operators: list[dict], outputs: list[int]) -> list[dict]:
    """The operators that some requested output depends on, in graph order."""
    needed = set(outputs)
    live = []
    for op in reversed(operators):
        if needed.intersection(op["outputs"]):
            live.append(op)
            needed.update(t for t in op["inputs"] if t >= 0)
    return live[::-1]
