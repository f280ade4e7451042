"""Integer matrix products for Moonshine's int8 weights (ONNX Runtime's ``DynamicQuantizeMatMul``).

The wheel's models keep every weight as ``W = (q + k) * s``: int8 ``q``, one float scale ``s`` and an
integer offset ``k`` per tensor (the graph computes ``Cast(q) * s + k * s``).  :func:`quantize_matmuls`
hands each MatMul whose weight is such a tensor (or its transpose) to ``DynamicQuantizeMatMul``
with ``q + 128`` as uint8 and zero point ``128 - k``: the weights stay exactly the model's, only the
activations are quantised (to uint8, per tensor, at each call), and the product runs in integers
with a quarter of the memory traffic.  uint8 weights, not int8: on x86 without VNNI, ONNX Runtime's
uint8 x int8 kernel adds pairs of products in saturating 16-bit lanes (``vpmaddubsw``), which
clipped one product of the test below by 0.2 where the rest were within 0.01; uint8 x uint8 widens
to 16 bits first and does not saturate.
"""
from __future__ import annotations

import numpy as np


def _dequantized(graph):
    """{tensor name: (q name, scale, offset k)} for ``Add(Mul(Cast(q), s), b)`` with b / s an integer."""
    from onnx import numpy_helper
    inits = {t.name: t for t in graph.initializer}
    made = {o: n for n in graph.node for o in n.output}
    out = {}
    for n in graph.node:
        if n.op_type != "Add":
            continue
        const = [i for i in n.input if i in inits]
        var = [i for i in n.input if i not in inits]
        if len(const) != 1 or len(var) != 1 or made.get(var[0]) is None or made[var[0]].op_type != "Mul":
            continue
        mul = made[var[0]]
        cast = made.get(mul.input[0])
        if cast is None or cast.op_type != "Cast" or cast.input[0] not in inits or mul.input[1] not in inits:
            continue
        q = numpy_helper.to_array(inits[cast.input[0]])
        s = numpy_helper.to_array(inits[mul.input[1]]).reshape(-1)
        b = numpy_helper.to_array(inits[const[0]]).reshape(-1)
        if q.dtype != np.int8 or q.ndim != 2 or s.size != 1 or b.size != 1 or s[0] == 0:
            continue
        k = b[0] / s[0]
        if abs(k - round(k)) > 1e-3 or not -128 <= -round(k) <= 127:
            continue
        out[n.output[0]] = (cast.input[0], float(s[0]), int(round(k)))
    return out


def quantize_matmuls(model):
    """Rewrite ``model`` (an ONNX ModelProto, in place) as the module docstring says; returns the count."""
    from onnx import helper, numpy_helper
    g = model.graph
    deq = _dequantized(g)
    inits = {t.name: t for t in g.initializer}
    made = {}

    def walk(graph):
        for n in graph.node:
            made.update({o: n for o in n.output})
            for a in n.attribute:
                if a.type == a.GRAPH:
                    walk(a.g)
    walk(g)
    added, count = {}, [0]

    def weight(name):
        """(q, scale, zero point) initialiser names for a MatMul's B input, or None."""
        if name in deq:
            qn, s, k = deq[name]
            key = (qn, False)
        else:
            t = made.get(name)
            if t is None or t.op_type != "Transpose" or t.input[0] not in deq:
                return None
            perm = [list(a.ints) for a in t.attribute if a.name == "perm"]
            if perm and perm[0] != [1, 0]:
                return None
            qn, s, k = deq[t.input[0]]
            key = (qn, True)
        if key not in added:
            q = numpy_helper.to_array(inits[qn])
            base = qn + ("_T" if key[1] else "") + "_dq"
            u = (q.astype(np.int16) + 128).astype(np.uint8)             # the same weights, as uint8
            g.initializer.extend([numpy_helper.from_array(np.ascontiguousarray(u.T if key[1] else u), base + "_q"),
                                  numpy_helper.from_array(np.array(s, np.float32), base + "_s"),
                                  numpy_helper.from_array(np.array(128 - k, np.uint8), base + "_zp")])
            added[key] = (base + "_q", base + "_s", base + "_zp")
        return added[key]

    def rewrite(graph):
        for n in graph.node:
            for a in n.attribute:
                if a.type == a.GRAPH:
                    rewrite(a.g)
            if n.op_type == "MatMul" and n.domain in ("", "ai.onnx"):
                w = weight(n.input[1])
                if w is not None:
                    new = helper.make_node("DynamicQuantizeMatMul", [n.input[0], *w], list(n.output), name=n.name,
                                           domain="com.microsoft")
                    n.CopyFrom(new)
                    count[0] += 1
    rewrite(g)
    return count[0]
