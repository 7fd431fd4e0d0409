"""The Torch port of the BlazePose networks against the TFLite runtime, on identical inputs."""

import numpy as np
import pytest
import torch

from drakecap.pose.network import TFLiteNet, _same_padding
from drakecap.pose.weights import MODELS, load_graph, tflite_path
from helpers import needs_blazepose

litert = pytest.importorskip("ai_edge_litert.interpreter",
                             reason="the TFLite runtime (pip install ai-edge-litert) is the oracle")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_torch_network_matches_tflite_runtime(name):
    needs_blazepose()
    graph = load_graph(name)
    net = TFLiteNet(graph).eval()
    interpreter = litert.Interpreter(model_path=str(tflite_path(name)))
    interpreter.allocate_tensors()
    size = graph["shapes"][graph["inputs"][0]][1]
    rng = np.random.default_rng(0)
    for image in (rng.uniform(-1, 1, (1, size, size, 3)), np.full((1, size, size, 3), 0.5)):
        image = image.astype(np.float32)
        interpreter.set_tensor(interpreter.get_input_details()[0]["index"], image)
        interpreter.invoke()
        expected = {o["name"]: interpreter.get_tensor(o["index"]) for o in interpreter.get_output_details()}
        with torch.inference_mode():
            outputs = net(torch.from_numpy(image))
        assert len(outputs) == len(expected)
        for tensor_id, output in zip(net.output_ids, outputs):
            reference = expected[graph["names"][tensor_id]]
            assert output.shape == reference.shape
            # Float32 sums in another order (TFLite's XNNPACK against Torch's kernels, which
            # differ between processors) leave 1e-6-1.3e-4 relative after the network's depth;
            # a wrong operator leaves order 1. 1e-3 relative, with an absolute floor for the
            # presence flag, a probability near 0 on these inputs.
            name_out = graph["names"][tensor_id]
            error = np.linalg.norm(output.numpy() - reference)
            assert error < 1e-3 * np.linalg.norm(reference) + 1e-6, (name_out, error)
            # And what the pipeline uses, in its own units: landmarks to 0.1 px of the crop,
            # world landmarks to 0.5 mm (measured: 0.008 px, 0.04 mm).
            if (name, name_out) in OUTPUT_BOUNDS:
                columns, bound = OUTPUT_BOUNDS[name, name_out]
                difference = np.abs(output.numpy() - reference).reshape(-1, columns[1])[:, columns[0]]
                assert difference.max() < bound, (name_out, difference.max())


# (network, output): ((the columns that hold positions, the columns per point), the largest
# difference allowed there, in the output's unit: pixels of the network's input, or metres).
OUTPUT_BOUNDS = {("pose_landmark_full", "Identity"): ((slice(0, 2), 5), 0.1),
                 ("pose_landmark_full", "Identity_4"): ((slice(0, 3), 3), 5e-4),
                 ("pose_detection", "Identity"): ((slice(0, 12), 12), 0.1)}


def test_pruned_network_keeps_only_what_the_outputs_need():
    needs_blazepose()
    graph = load_graph("pose_landmark_full")
    full = TFLiteNet(graph)
    pruned = TFLiteNet(graph, outputs=["Identity", "Identity_1", "Identity_4"])
    assert len(pruned.operators) < len(full.operators)
    image = torch.rand(1, 256, 256, 3)
    with torch.inference_mode():
        a, b = full(image), pruned(image)
    for name, tensor in zip(("Identity", "Identity_1", "Identity_4"), b):
        index = [graph["names"][t] for t in full.output_ids].index(name)
        assert torch.equal(a[index], tensor)
    with pytest.raises(ValueError, match="unknown outputs"):
        TFLiteNet(graph, outputs=["nope"])


@pytest.mark.parametrize("size,kernel,stride,expected", [
    (224, 3, 2, (0, 1)),      # TFLite puts the odd pixel after
    (224, 5, 1, (2, 2)),
    (7, 3, 1, (1, 1)),
    (112, 2, 2, (0, 0)),
])
def test_same_padding_follows_tflite(size, kernel, stride, expected):
    assert _same_padding(size, kernel, stride, 1) == expected
