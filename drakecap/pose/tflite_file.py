"""Reads a .tflite flatbuffer into a plain, Torch-free description of its graph.

Constant sub-expressions (the fp16 weights, some stored sparse, behind DENSIFY and
DEQUANTIZE ops) are folded here, so the graph that remains holds only the
operators that touch the image. The result is plain Python and numpy: it can be
saved with torch.save(weights_only) or inspected in a test.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import tflite
from tflite.ActivationFunctionType import ActivationFunctionType
from tflite.Padding import Padding
from tflite.utils import opcode2name

from drakecap.errors import DrakecapError

_NUMPY_TYPES = {
    tflite.TensorType.FLOAT32: np.float32,
    tflite.TensorType.FLOAT16: np.float16,
    tflite.TensorType.INT32: np.int32,
    tflite.TensorType.UINT8: np.uint8,
    tflite.TensorType.INT8: np.int8,
    tflite.TensorType.INT64: np.int64,
}

_ACTIVATIONS = {
    ActivationFunctionType.NONE: "none",
    ActivationFunctionType.RELU: "relu",
    ActivationFunctionType.RELU6: "relu6",
    ActivationFunctionType.RELU_N1_TO_1: "relu_n1_to_1",
    ActivationFunctionType.TANH: "tanh",
}

_WINDOW = {"padding": "Padding", "stride_h": "StrideH", "stride_w": "StrideW"}
_CONV = {**_WINDOW, "dilation_h": "DilationHFactor", "dilation_w": "DilationWFactor",
         "activation": "FusedActivationFunction"}
_POOL = {**_WINDOW, "filter_h": "FilterHeight", "filter_w": "FilterWidth",
         "activation": "FusedActivationFunction"}
# Per operator: (options class, {our key: accessor name}).
_OPTIONS = {
    "CONV_2D": (tflite.Conv2DOptions, _CONV),
    "DEPTHWISE_CONV_2D": (tflite.DepthwiseConv2DOptions, {**_CONV, "depth_multiplier": "DepthMultiplier"}),
    "ADD": (tflite.AddOptions, {"activation": "FusedActivationFunction"}),
    "MUL": (tflite.MulOptions, {"activation": "FusedActivationFunction"}),
    "CONCATENATION": (tflite.ConcatenationOptions, {"axis": "Axis", "activation": "FusedActivationFunction"}),
    "MAX_POOL_2D": (tflite.Pool2DOptions, _POOL),
    "AVERAGE_POOL_2D": (tflite.Pool2DOptions, _POOL),
    "RESIZE_BILINEAR": (tflite.ResizeBilinearOptions, {
        "align_corners": "AlignCorners", "half_pixel_centers": "HalfPixelCenters"}),
    "DEPTH_TO_SPACE": (tflite.DepthToSpaceOptions, {"block_size": "BlockSize"}),
}


@dataclass
class Operator:
    """One operator of the graph: its type, tensor ids in and out, and its options."""

    type: str
    inputs: list[int]
    outputs: list[int]
    options: dict = field(default_factory=dict)


@dataclass
class Graph:
    """A TFLite subgraph after constant folding.

    constants: tensor id -> numpy array (float32 weights, int32 shapes and paddings).
    shapes: tensor id -> shape as TFLite states it (NHWC for images).
    """

    operators: list[Operator]
    constants: dict[int, np.ndarray]
    shapes: dict[int, list[int]]
    inputs: list[int]
    outputs: list[int]
    names: dict[int, str]


def read_tflite(path) -> Graph:
    """Parses `path`; raises DrakecapError if it is not a model this reader supports."""
    data = open(path, "rb").read()
    try:
        model = tflite.Model.GetRootAsModel(data, 0)
        if model.SubgraphsLength() != 1:
            raise DrakecapError(f"{path}: expected one subgraph, found {model.SubgraphsLength()}")
        subgraph = model.Subgraphs(0)
    except (IndexError, ValueError) as error:
        raise DrakecapError(f"{path}: not a TFLite model ({error})") from None

    shapes, names, constants, sparse = {}, {}, {}, {}
    for tensor_id in range(subgraph.TensorsLength()):
        tensor = subgraph.Tensors(tensor_id)
        shapes[tensor_id] = [int(d) for d in tensor.ShapeAsNumpy()] if tensor.ShapeLength() else []
        names[tensor_id] = tensor.Name().decode()
        buffer = model.Buffers(tensor.Buffer())
        if buffer.DataLength() == 0:
            continue
        values = buffer.DataAsNumpy().view(_NUMPY_TYPES[tensor.Type()])
        if tensor.Sparsity() is not None:
            sparse[tensor_id] = (values, tensor.Sparsity())
        else:
            constants[tensor_id] = values.reshape(shapes[tensor_id])

    operators = []
    for op_index in range(subgraph.OperatorsLength()):
        op = subgraph.Operators(op_index)
        code = model.OperatorCodes(op.OpcodeIndex())
        op_type = opcode2name(max(code.BuiltinCode(), code.DeprecatedBuiltinCode()))
        inputs = [int(i) for i in op.InputsAsNumpy()]
        outputs = [int(i) for i in op.OutputsAsNumpy()]
        if op_type == "DENSIFY":
            values, sparsity = sparse[inputs[0]]
            constants[outputs[0]] = densify(values, sparsity, shapes[outputs[0]])
        elif op_type == "DEQUANTIZE" and inputs[0] in constants:
            constants[outputs[0]] = constants[inputs[0]].astype(np.float32)
        else:
            operators.append(Operator(op_type, inputs, outputs, _read_options(op, op_type)))
    return Graph(operators, constants, shapes,
                 [int(i) for i in subgraph.InputsAsNumpy()],
                 [int(i) for i in subgraph.OutputsAsNumpy()], names)


def _read_options(op, op_type: str) -> dict:
    if op_type not in _OPTIONS:
        return {}
    options_class, keys = _OPTIONS[op_type]
    table = op.BuiltinOptions()
    options = options_class()
    options.Init(table.Bytes, table.Pos)
    values = {key: getattr(options, accessor)() for key, accessor in keys.items()}
    if "activation" in values:
        values["activation"] = _ACTIVATIONS[values["activation"]]
    if "padding" in values:
        values["padding"] = "same" if values["padding"] == Padding.SAME else "valid"
    return values


def densify(values: np.ndarray, sparsity, shape: list[int]) -> np.ndarray:
    """Expands a TFLite sparse tensor (dense and CSR dimensions, optional blocks).

    The stored values follow the traversal order; dimensions past the tensor's
    rank are block dimensions, each splitting the original dimension block_map names.
    """
    traversal = [int(d) for d in sparsity.TraversalOrderAsNumpy()]
    block_map = [int(d) for d in sparsity.BlockMapAsNumpy()] if sparsity.BlockMapLength() else []
    rank = len(shape)
    dims = [sparsity.DimMetadata(i) for i in range(sparsity.DimMetadataLength())]
    block_sizes = {rank + i: dims[traversal.index(rank + i)].DenseSize() for i in range(len(block_map))}

    dense = np.zeros(shape, dtype=values.dtype)
    cursor = itertools.count()

    def visit(level: int, parent: int, index: list[int]):
        metadata = dims[level]
        if metadata.Format() == tflite.DimensionType.DENSE:
            children = [(parent * metadata.DenseSize() + i, i) for i in range(metadata.DenseSize())]
        else:
            segments = _int_vector(metadata.ArraySegmentsType(), metadata.ArraySegments())
            indices = _int_vector(metadata.ArrayIndicesType(), metadata.ArrayIndices())
            children = [(k, int(indices[k])) for k in range(segments[parent], segments[parent + 1])]
        for child, position in children:
            index[traversal[level]] = position
            if level + 1 < len(dims):
                visit(level + 1, child, index)
            else:
                original = list(index[:rank])
                for block, dim in enumerate(block_map):
                    original[dim] = index[dim] * block_sizes[rank + block] + index[rank + block]
                dense[tuple(original)] = values[next(cursor)]

    visit(0, 0, [0] * len(dims))
    return dense.astype(np.float32) if dense.dtype == np.float16 else dense


def _int_vector(kind, table) -> np.ndarray:
    vector_class = {
        tflite.SparseIndexVector.Int32Vector: tflite.Int32Vector,
        tflite.SparseIndexVector.Uint16Vector: tflite.Uint16Vector,
        tflite.SparseIndexVector.Uint8Vector: tflite.Uint8Vector,
    }[kind]
    vector = vector_class()
    vector.Init(table.Bytes, table.Pos)
    return vector.ValuesAsNumpy()
