#!/usr/bin/env python3
"""Builds the tiny ONNX models the detection tests run (tests/data/onnx/*.onnx).

Each model takes `images` [1, 3, 64, 64] (float, RGB, 0-1, as YOLO exports do) and returns a
known constant table plus one score that equals the mean of the input tensor, so a test can
check decoding, thresholds, NMS, the letterbox padding (114) and the 1/255 scaling exactly:

- yolov5_like.onnx  `output0` [1, 10, 8]: rows cx, cy, w, h, objectness, 3 class scores
- yolov8_like.onnx  `output0` [1, 7, 10]: the same boxes as columns, 4 + 3 class scores, no objectness
- bad_output.onnx   `output0` [1, 10]: not a detection layout (the loader must refuse it)
- yolov5_batch.onnx `images` [batch, 3, 64, 64] → `output0` [batch, 10, 8]: yolov5_like with a
  dynamic batch, each image's row-4 score the mean of that image (tests batched inference)

Boxes are in the 64×64 network input. Row 4's class-1 score (YOLOv5: its objectness, class 1
being 1) is mean(images). Usage: python3 tools/make_test_onnx.py [OUT_DIR]; needs the `onnx`
and `numpy` packages (pip install onnx numpy). No weights are downloaded.
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

# (cx, cy, w, h, objectness, class0, class1, class2) in network pixels.
ROWS = [
    (20, 20, 10, 10, 0.9, 0.1, 0.9, 0.2),  # kept: class 1, 0.81
    (21, 20, 10, 10, 0.8, 0.1, 0.9, 0.2),  # class 1, 0.72, IoU 0.82 with row 0: suppressed
    (40, 40, 8, 12, 0.6, 0.9, 0.1, 0.1),  # class 0, 0.54: only when class 0 is wanted
    (50, 20, 6, 6, 0.2, 0.1, 0.9, 0.1),  # class 1, 0.18: under the confidence threshold
    (30, 40, 10, 10, 0.0, 0.0, 1.0, 0.0),  # class 1, score = mean(images)
    (26, 20, 10, 10, 0.7, 0.0, 0.5, 0.0),  # class 1, 0.35, IoU 0.25 with row 0: kept
] + [(0, 0, 0, 0, 0, 0, 0, 0)] * 4
MEAN_ROW = 4


def model(output_shape, constant, mask, name):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, output_shape)
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], axes=[0, 1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["mask", "mean"], ["scaled"]),
        helper.make_node("Add", ["constant", "scaled"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(constant.astype(np.float32), "constant"),
        numpy_helper.from_array(mask.astype(np.float32), "mask"),
    ]
    graph = helper.make_graph(nodes, name, [images], [out], inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="aviary-tools")
    m.ir_version = 8
    onnx.checker.check_model(m)
    return m


def batch_model(constant, mask):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, ["batch", 3, 64, 64])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["batch", 10, 8])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean4"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Reshape", ["mean4", "shape"], ["mean"]),
        helper.make_node("Mul", ["mask", "mean"], ["scaled"]),
        helper.make_node("Add", ["constant", "scaled"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(constant.astype(np.float32), "constant"),
        numpy_helper.from_array(mask.astype(np.float32), "mask"),
        numpy_helper.from_array(np.array([-1, 1, 1], dtype=np.int64), "shape"),
    ]
    graph = helper.make_graph(nodes, "yolov5_batch", [images], [out], inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="aviary-tools")
    m.ir_version = 8
    onnx.checker.check_model(m)
    return m


def main():
    out_dir = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "tests", "data", "onnx")
    os.makedirs(out_dir, exist_ok=True)
    v5 = np.array(ROWS, dtype=np.float32)[None]  # [1, 10, 8]
    v5_mask = np.zeros_like(v5)
    v5_mask[0, MEAN_ROW, 4] = 1.0  # objectness = mean; class 1 = 1
    onnx.save(model([1, 10, 8], v5, v5_mask, "yolov5_like"), os.path.join(out_dir, "yolov5_like.onnx"))

    rows = np.array(ROWS, dtype=np.float32)
    v8 = np.concatenate([rows[:, :4], rows[:, 5:]], axis=1).T[None]  # [1, 7, 10]
    v8 = v8.copy()
    v8[0, 4 + 1, MEAN_ROW] = 0.0
    v8_mask = np.zeros_like(v8)
    v8_mask[0, 4 + 1, MEAN_ROW] = 1.0  # class-1 score = mean
    onnx.save(model([1, 7, 10], v8, v8_mask, "yolov8_like"), os.path.join(out_dir, "yolov8_like.onnx"))

    onnx.save(batch_model(v5, v5_mask), os.path.join(out_dir, "yolov5_batch.onnx"))

    bad = np.zeros((1, 10), dtype=np.float32)
    onnx.save(model([1, 10], bad, bad.copy(), "bad_output"), os.path.join(out_dir, "bad_output.onnx"))


if __name__ == "__main__":
    main()
