"""VTONShoes training: dataset reading, the networks of the paper, training, ONNX export."""
