"""ONNX Runtime's ORT format -> an ONNX model, so ONNX Runtime can optimise it again.

The Moonshine models in the ``moonshine-cpp`` wheel (:mod:`assist.speech.moonshine`) are ORT-format
files whose weights are int8 with one float scale per tensor: ``Cast(int8 W) * scale`` feeds every
MatMul.  An ORT-format model is loaded as it was saved, so that dequantisation runs again on every
call: 32768 x 416 and 416 x 3328 tensors cast and scaled per decoder step, 0.18 s of a 0.20 s step
(ONNX Runtime's profiler, this machine).  Written back as an ONNX graph, the same nodes and
initialisers, ONNX Runtime's constant folding computes each float weight once at load (0.022 s a
step).  The numbers the model computes are the same: the folded weights are the products the graph
would compute.

The ORT format is a FlatBuffer (``onnxruntime/core/flatbuffers/schema/ort.fbs``); the reader classes
are the ones ``onnxruntime.tools.ort_format_model`` ships with ONNX Runtime.
"""
from __future__ import annotations


def _text(x):
    return x.decode("utf-8") if isinstance(x, bytes) else (x or "")


def _tensor(t):
    from onnx import TensorProto
    tp = TensorProto()
    tp.name = _text(t.Name())
    tp.data_type = t.DataType()
    tp.dims.extend(t.Dims(i) for i in range(t.DimsLength()))
    if t.StringDataLength():
        tp.string_data.extend(t.StringData(i) for i in range(t.StringDataLength()))
    elif t.RawDataLength():
        tp.raw_data = t.RawDataAsNumpy().tobytes()
    return tp


def _value_info(v):
    from onnx import helper
    from onnxruntime.tools.ort_format_model.ort_flatbuffers_py.fbs.DimensionValueType import DimensionValueType
    from onnxruntime.tools.ort_format_model.ort_flatbuffers_py.fbs.TensorTypeAndShape import TensorTypeAndShape
    from onnxruntime.tools.ort_format_model.ort_flatbuffers_py.fbs.TypeInfoValue import TypeInfoValue
    name, ti = _text(v.Name()), v.Type()
    if ti is None or ti.ValueType() != TypeInfoValue.tensor_type:
        raise ValueError(f"graph input/output {name!r} is not a tensor")
    tt = TensorTypeAndShape()
    tab = ti.Value()
    tt.Init(tab.Bytes, tab.Pos)
    shape, sh = None, tt.Shape()
    if sh is not None:
        shape = []
        for i in range(sh.DimLength()):
            dv = sh.Dim(i).Value()
            if dv is not None and dv.DimType() == DimensionValueType.VALUE:
                shape.append(dv.DimValue())
            elif dv is not None and dv.DimType() == DimensionValueType.PARAM:
                shape.append(_text(dv.DimParam()))
            else:
                shape.append(None)
    return helper.make_tensor_value_info(name, tt.ElemType(), shape)


def _attribute(a):
    from onnx import AttributeProto
    from onnxruntime.tools.ort_format_model.ort_flatbuffers_py.fbs.AttributeType import AttributeType as T
    ap = AttributeProto()
    ap.name = _text(a.Name())
    kind = a.Type()
    if kind == T.FLOAT:
        ap.type, ap.f = ap.FLOAT, a.F()
    elif kind == T.INT:
        ap.type, ap.i = ap.INT, a.I()
    elif kind == T.STRING:
        ap.type, ap.s = ap.STRING, a.S() or b""
    elif kind == T.TENSOR:
        ap.type = ap.TENSOR
        ap.t.CopyFrom(_tensor(a.T()))
    elif kind == T.GRAPH:
        ap.type = ap.GRAPH
        ap.g.CopyFrom(_graph(a.G(), ap.name))
    elif kind == T.FLOATS:
        ap.type = ap.FLOATS
        ap.floats.extend(a.Floats(i) for i in range(a.FloatsLength()))
    elif kind == T.INTS:
        ap.type = ap.INTS
        ap.ints.extend(a.Ints(i) for i in range(a.IntsLength()))
    elif kind == T.STRINGS:
        ap.type = ap.STRINGS
        ap.strings.extend(a.Strings(i) for i in range(a.StringsLength()))
    elif kind == T.TENSORS:
        ap.type = ap.TENSORS
        ap.tensors.extend(_tensor(a.Tensors(i)) for i in range(a.TensorsLength()))
    elif kind == T.GRAPHS:
        ap.type = ap.GRAPHS
        ap.graphs.extend(_graph(a.Graphs(i), ap.name) for i in range(a.GraphsLength()))
    else:
        raise ValueError(f"attribute {ap.name!r} of type {kind} is not supported")
    return ap


def _graph(g, name):
    from onnx import NodeProto, helper
    args = {_text(g.NodeArgs(i).Name()): g.NodeArgs(i) for i in range(g.NodeArgsLength())}
    if g.SparseInitializersLength():
        raise ValueError("sparse initialisers are not supported")
    inits = [_tensor(g.Initializers(i)) for i in range(g.InitializersLength())]
    nodes = []
    for nd in sorted((g.Nodes(i) for i in range(g.NodesLength())), key=lambda n: n.Index()):
        if nd.Type() != 0:
            raise ValueError(f"node {_text(nd.Name())!r} is a fused node (saved after partitioning)")
        n = NodeProto()
        n.op_type, n.domain, n.name = _text(nd.OpType()), _text(nd.Domain()), _text(nd.Name())
        n.input.extend(_text(nd.Inputs(j)) for j in range(nd.InputsLength()))
        n.output.extend(_text(nd.Outputs(j)) for j in range(nd.OutputsLength()))
        n.attribute.extend(_attribute(nd.Attributes(j)) for j in range(nd.AttributesLength()))
        nodes.append(n)
    init_names = {t.name for t in inits}
    inputs = [_text(g.Inputs(i)) for i in range(g.InputsLength())]
    outputs = [_text(g.Outputs(i)) for i in range(g.OutputsLength())]
    return helper.make_graph(nodes, name, [_value_info(args[n]) for n in inputs if n not in init_names],
                             [_value_info(args[n]) for n in outputs], initializer=inits)


def to_onnx(data):
    """The ONNX ``ModelProto`` of an ORT-format model (``bytes`` of a ``.ort`` file).

    Raises
    ------
    ValueError
        When the file is not an ORT-format model, or uses what ONNX cannot hold (fused nodes).
    """
    from onnx import helper
    from onnxruntime.tools.ort_format_model.ort_flatbuffers_py.fbs.InferenceSession import InferenceSession
    if len(data) < 8 or data[4:8] != b"ORTM":
        raise ValueError("not an ORT-format model (no 'ORTM' identifier)")
    model = InferenceSession.GetRootAs(data, 0).Model()
    opsets = [helper.make_opsetid(_text(model.OpsetImport(i).Domain()), model.OpsetImport(i).Version())
              for i in range(model.OpsetImportLength())]
    return helper.make_model(_graph(model.Graph(), "main"), opset_imports=opsets, ir_version=model.IrVersion())
