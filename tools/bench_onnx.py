#!/usr/bin/python3
"""Exports the benchmark's H = 512 PV-LSTM weights to ONNX, for the ONNX Runtime anchor
of scripts/bench.sh (tools/bench_onnxruntime.mjs times the files).

    /usr/bin/python3 tools/bench_onnx.py --data DIR [--no-int8]

For each benchmark shape (bench_torch.SHAPES), DIR/onnx_h512_<shape>.onnx is the
computation bench_torch.py times, traced by torch.onnx.export (opset 14; decoder loops
unrolled, encoders as ONNX LSTM nodes): `observed` [N, T_obs, D] (N dynamic) to `boxes`
and `attributes` or `crossing`. Beside each (unless --no-int8), _i8.onnx: weight_hh int8
per gate row, h quantized at each step by DynamicQuantizeLinear into MatMulInteger, the
encoders unrolled (ONNX has no int8 LSTM); a symbolic function emits these nodes, as
Debian's torch image lacks the onnx packages that onnxruntime.quantization needs.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_torch  # noqa: E402
import safetensors_io  # noqa: E402

OPSET = 14
HIDDEN = bench_torch.HIDDEN_2D  # make-data writes the 2D weights at this hidden size only


def int8_modules() -> tuple[type, type]:
    """(LSTM, LSTMCell) stand-ins with int8 recurrent products, for the int8 export:
    called as nn.LSTM (a [T, N, D] sequence from zeros) and nn.LSTMCell are by
    PVLSTM.forward, so the float model's code traces unchanged."""
    import torch

    class QuantizedMatMul(torch.autograd.Function):
        """x [N, K] float times w_q [K, M] int8 with column scales w_scale [M]."""

        @staticmethod
        def forward(ctx: Any, x: torch.Tensor, w_q: torch.Tensor, w_scale: torch.Tensor) -> torch.Tensor:
            # Only traced for its shape: ONNX Runtime computes the symbolic graph below.
            return x @ (w_q.float() * w_scale)

        @staticmethod
        def symbolic(g: Any, x: Any, w_q: Any, w_scale: Any) -> Any:
            x_q, x_scale, x_zero = g.op("DynamicQuantizeLinear", x, outputs=3)
            product = g.op("Cast", g.op("MatMulInteger", x_q, w_q, x_zero), to_i=1)  # int32 to float
            return g.op("Mul", product, g.op("Mul", x_scale, w_scale))

    class Gates(torch.nn.Module):
        def __init__(self, w_ih: torch.Tensor, w_hh: torch.Tensor, bias: torch.Tensor) -> None:
            super().__init__()
            scale = w_hh.abs().amax(dim=1).clamp(min=torch.finfo(torch.float32).tiny) / 127
            self.register_buffer("w_ih_t", w_ih.t().contiguous())
            self.register_buffer("w_hh_q", torch.round(w_hh / scale[:, None]).to(torch.int8).t().contiguous())
            self.register_buffer("scale", scale)
            self.register_buffer("bias", bias)

        def step(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            gates = x @ self.w_ih_t + QuantizedMatMul.apply(h, self.w_hh_q, self.scale) + self.bias
            i, f, g, o = gates.chunk(4, dim=1)  # PyTorch's gate order
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            return torch.sigmoid(o) * torch.tanh(c), c

    class LSTM(Gates):
        def __init__(self, m: torch.nn.LSTM) -> None:
            super().__init__(m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0 + m.bias_hh_l0)
            self.hidden = m.hidden_size

        def forward(self, seq: torch.Tensor) -> tuple[None, tuple[torch.Tensor, torch.Tensor]]:
            h = c = seq.new_zeros(seq.shape[1], self.hidden)
            for t in range(seq.shape[0]):
                h, c = self.step(seq[t], h, c)
            return None, (h[None], c[None])

    class LSTMCell(Gates):
        def __init__(self, m: torch.nn.LSTMCell) -> None:
            super().__init__(m.weight_ih, m.weight_hh, m.bias_ih + m.bias_hh)

        def forward(self, x: torch.Tensor, hc: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            return self.step(x, *hc)

    return LSTM, LSTMCell


def export(data: str, shape: bench_torch.Shape, int8: bool = False) -> str:
    import torch

    import pvlstm_torch

    tensors, meta = safetensors_io.load_file(bench_torch.weights_path(data, HIDDEN, shape))
    model = pvlstm_torch.model_from_tensors(tensors, torch.float32, attribute=not shape.crossing,
                                            crossing=shape.crossing)
    if int8:
        lstm, cell = int8_modules()
        with torch.no_grad():
            for name in ("speed_encoder", "pos_encoder"):
                if hasattr(model, name):  # a P-LSTM has no pos_encoder
                    setattr(model, name, lstm(getattr(model, name)))
            for name in ("speed_decoder", "crossing_decoder", "attrib_decoder"):
                setattr(model, name, cell(getattr(model, name)))
    opts = bench_torch.forward_options(meta, shape)

    class Predict(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def forward(self, observed: torch.Tensor):  # type: ignore[no-untyped-def]
            boxes, probs = bench_torch.forward(self.model, observed, shape, opts)
            return boxes if probs is None else (boxes, probs)

    outputs = ["boxes"] + (["attributes"] if shape.attribute else ["crossing"] if shape.crossing else [])
    path = os.path.join(data, f"onnx_h{HIDDEN}_{shape.name}{'_i8' if int8 else ''}.onnx")
    example = torch.zeros(2, shape.observe, shape.box_dim)
    with warnings.catch_warnings():
        # The tracer's notes on the shape checks (constant for a given T_obs) and on
        # LSTM batch sizes (the encoders start from zeros, so any batch size works).
        warnings.simplefilter("ignore")
        torch.onnx.export(Predict().eval(), (example,), path, opset_version=OPSET, input_names=["observed"],
                          output_names=outputs, dynamic_axes={n: {0: "batch"} for n in ["observed", *outputs]})
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="bench_torch.py make-data directory")
    p.add_argument("--no-int8", action="store_true", help="skip the int8 (_i8.onnx) models")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    for shape in bench_torch.SHAPES:
        print(f"wrote {export(args.data, shape)}")
        if not args.no_int8:
            print(f"wrote {export(args.data, shape, int8=True)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
