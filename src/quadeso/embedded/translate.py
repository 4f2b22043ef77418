"""C99 from the compiled blocks' own Python: the translator behind ``quadeso export``.

The blocks' hot functions are written in the subset of Python that numba compiles, with
fixed-size arrays and numpy records whose shapes are known from their dtypes.  This module
translates such a function, and every function it calls, into C99: records become structs
(one per dtype, fields in dtype order, so a C struct and its numpy mirror share one layout),
arrays become pointers with shapes tracked at translation time, ``for i in range(...)``
becomes a counted loop, and a call becomes a call of the callee's own translation,
specialized on the argument types.  Nothing is written twice: the C is the blocks' code.

What translates (and anything else is refused with the file and line):

* statements: assignment (also to tuples of names and to array elements, slices and record
  fields), augmented assignment, ``if``/``elif``/``else`` (branches whose test is a constant
  are pruned), ``for`` over ``range``, ``while``, ``break``, ``continue``, ``return``, calls;
* expressions: numbers, arithmetic (``/`` is true division, ``//`` and ``%`` floor as in
  Python, ``**``), comparisons (chained too), ``and``/``or``/``not``, conditional
  expressions, ``abs``/``min``/``max``/``float``/``int``, ``math`` functions, ``np.inf`` and
  ``np.nan``, ``a.shape[k]`` and ``len(a)``;
* names: locals, arguments, and module-level numbers, tuples of numbers (static const
  arrays) and modules; functions returning a tuple return it through pointers.

Precision: with ``real = "float"`` every float64 becomes float, literals get an ``f`` suffix
and the math functions their float forms; integers stay int64_t.
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap
import types
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadeso.errors import ConfigError


class TranslationError(ConfigError):
    """A function uses Python that the C translation does not take (file and line named)."""


# ---------------------------------------------------------------------------------------------
# Types


@dataclass(frozen=True)
class Scalar:
    """A number: kind ``f`` (real), ``i`` (int64) or ``b`` (truth value, int in C)."""

    kind: str


@dataclass(frozen=True)
class Array:
    """A C-contiguous view: element kind ``f`` or ``i`` and a static shape."""

    kind: str
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        """Number of elements."""
        return int(np.prod(self.shape)) if self.shape else 1


@dataclass(frozen=True)
class Record:
    """A pointer to the struct of a numpy record dtype."""

    dtype: np.dtype


@dataclass(frozen=True)
class TupleOf:
    """Several values returned at once (through pointers in C)."""

    items: tuple[Any, ...]


REAL, INT, BOOL = Scalar("f"), Scalar("i"), Scalar("b")


def kind_of_dtype(dt: np.dtype) -> str:
    if dt.kind == "f":
        return "f"
    if dt.kind in "iub":
        return "i"
    raise TranslationError(f"dtype {dt} has no C form here")


def unify(a: Any, b: Any) -> Any:
    if a == b:
        return a
    if isinstance(a, Scalar) and isinstance(b, Scalar):
        if "f" in (a.kind, b.kind):
            return REAL
        return INT
    raise TranslationError(f"a variable takes values of two types: {a} and {b}")


@dataclass
class Value:
    """A C expression and its type; ``const`` holds the Python value of a constant."""

    c: str
    type: Any
    const: Any = None


# ---------------------------------------------------------------------------------------------
# Structs


@dataclass
class Structs:
    """C structs of numpy record dtypes, named once each, and their numpy mirrors."""

    real: str
    names: dict[Any, str] = field(default_factory=dict)
    order: list[np.dtype] = field(default_factory=list)
    docs: dict[Any, str] = field(default_factory=dict)

    def name(self, dt: np.dtype, hint: str = "record", doc: str = "") -> str:
        """The struct name of ``dt`` (registered as ``hint`` on first use, nested first)."""
        key = dt.descr.__repr__()
        if key not in self.names:
            for sub, *_ in (dt.fields or {}).values():
                if sub.names is not None:
                    self.name(sub, f"{hint}_{len(self.names)}")
                elif sub.subdtype is not None and sub.subdtype[0].names is not None:
                    self.name(sub.subdtype[0], f"{hint}_{len(self.names)}")
            base = hint
            taken = set(self.names.values())
            n = 1
            while base in taken:
                n += 1
                base = f"{hint}_{n}"
            self.names[key] = base
            self.order.append(dt)
            if doc:
                self.docs[key] = doc
        return self.names[key]

    def c_type(self, dt: np.dtype) -> str:
        """The C type of one element of dtype ``dt``."""
        if dt.names is not None:
            return self.name(dt)
        return self.real if kind_of_dtype(dt) == "f" else "int64_t"

    def definitions(self, comments: dict[str, dict[str, str]] | None = None) -> str:
        """Every struct, nested ones first."""
        comments = comments or {}
        out = []
        for dt in self.order:
            name = self.names[dt.descr.__repr__()]
            doc = self.docs.get(dt.descr.__repr__())
            lines = [f"/* {line} */" for line in textwrap.wrap(doc, 90)] if doc else []
            lines.append(f"typedef struct {name} {{")
            for fname in dt.names:
                sub, _ = dt.fields[fname][:2]
                base = sub.subdtype[0] if sub.subdtype is not None else sub
                dims = "".join(f"[{n}]" for n in (sub.shape or ()))
                note = comments.get(name, {}).get(fname)
                tail = f"  /* {note} */" if note else ""
                lines.append(f"    {self.c_type(base)} {c_name(fname)}{dims};{tail}")
            lines.append(f"}} {name};")
            out.append("\n".join(lines))
        return "\n\n".join(out)

    def mirror(self, dt: np.dtype) -> np.dtype:
        """The numpy dtype with the C struct's layout at this precision (aligned as C)."""
        fields = []
        for fname in dt.names:
            sub = dt.fields[fname][0]
            base = sub.subdtype[0] if sub.subdtype is not None else sub
            shape = sub.shape
            if base.names is not None:
                item = self.mirror(base)
            elif kind_of_dtype(base) == "f":
                item = np.dtype("f4" if self.real == "float" else "f8")
            else:
                item = np.dtype("i8")
            fields.append((fname, item, shape) if shape else (fname, item))
        return np.dtype(fields, align=True)


C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double",
              "else", "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long",
              "register", "restrict", "return", "short", "signed", "sizeof", "static",
              "struct", "switch", "typedef", "union", "unsigned", "void", "volatile", "while",
              "bool", "true", "false"}


def c_name(name: str) -> str:
    """A C identifier for a Python name (C keywords get a trailing underscore)."""
    return name + "_" if name in C_KEYWORDS else name


# ---------------------------------------------------------------------------------------------
# The translator


BUILTINS = ("abs", "min", "max", "float", "int", "bool", "len", "range")
MATH_FUNCTIONS = {"sqrt", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "exp", "log",
                  "fabs", "copysign", "floor", "ceil", "hypot", "pow", "tanh", "sinh", "cosh",
                  "log10", "fmod"}
PREDICATES = {"isfinite": "isfinite", "isnan": "isnan", "isinf": "isinf"}


@dataclass
class Function:
    """One translated function: its C name, signature text and body."""

    name: str
    params: list[tuple[str, Any]]
    returns: Any
    body: list[str]
    source: str


class Translator:
    """Translates jit functions into C functions of one translation unit."""

    def __init__(self, real: str = "double", prefix: str = "qd_") -> None:
        if real not in ("double", "float"):
            raise ValueError(real)
        self.real = real
        self.prefix = prefix
        self.structs = Structs(real)
        self.functions: dict[tuple, Function] = {}
        self.order: list[Function] = []
        self.constants: dict[str, str] = {}
        self.helpers: set[str] = set()

    # -- entry ---------------------------------------------------------------------------------
    def function(self, fn: Any, arg_types: list[Any], name: str | None = None) -> Function:
        """The C function of ``fn`` (a numba dispatcher or Python function) for ``arg_types``."""
        py = getattr(fn, "py_func", fn)
        key = (py, tuple(_type_key(t) for t in arg_types))
        if key in self.functions:
            return self.functions[key]
        source = textwrap.dedent(inspect.getsource(py))
        tree = ast.parse(source)
        fdef = tree.body[0]
        if not isinstance(fdef, ast.FunctionDef):
            raise TranslationError(f"{py.__qualname__} is not a plain function")
        env = dict(py.__globals__)
        module = py.__module__.rsplit(".", 1)[-1]
        c_fn = name or f"{self.prefix}{module}_{py.__name__.lstrip('_')}"
        taken = {f.name for f in self.functions.values()}
        base, n = c_fn, 1
        while c_fn in taken:
            n += 1
            c_fn = f"{base}_{n}"
        body = _FunctionBody(self, py, fdef, env, arg_types, c_fn)
        func = body.translate()
        self.functions[key] = func
        self.order.append(func)
        return func

    # -- output --------------------------------------------------------------------------------
    def signature(self, f: Function) -> str:
        """The C declaration of ``f`` (without the semicolon)."""
        params = []
        for pname, ptype in f.params:
            params.append(self.param_decl(pname, ptype))
        ret = "void"
        if isinstance(f.returns, Scalar):
            ret = self.scalar_c(f.returns)
        elif isinstance(f.returns, TupleOf):
            for i, t in enumerate(f.returns.items):
                params.append(f"{self.scalar_c(t)} *ret{i}")
        return (f"static {ret} {f.name}("
                f"{', '.join(params) if params else 'void'})")

    def param_decl(self, pname: str, ptype: Any) -> str:
        """The C declaration of one parameter."""
        if isinstance(ptype, Scalar):
            return f"{self.scalar_c(ptype)} {c_name(pname)}"
        if isinstance(ptype, Array):
            return f"{self.elem_c(ptype.kind)} *{c_name(pname)}"
        if isinstance(ptype, Record):
            return f"{self.structs.name(ptype.dtype)} *{c_name(pname)}"
        raise TranslationError(f"parameter {pname} of type {ptype}")

    def scalar_c(self, t: Scalar) -> str:
        """The C type of a scalar."""
        return self.real if t.kind == "f" else "int64_t"

    def elem_c(self, kind: str) -> str:
        """The C type of an array element of ``kind``."""
        return self.real if kind == "f" else "int64_t"

    def real_literal(self, v: float) -> str:
        """A C literal of the real ``v`` at the precision (NAN and INFINITY from math.h)."""
        if math.isnan(v):
            return "NAN"
        if math.isinf(v):
            return "INFINITY" if v > 0 else "(-INFINITY)"
        text = repr(float(v))
        if "e" not in text and "." not in text:
            text += ".0"
        return text + ("f" if self.real == "float" else "")

    def math_name(self, name: str) -> str:
        """The math.h function ``name`` at the precision (``sqrtf`` for float)."""
        return name + ("f" if self.real == "float" else "")

    def definitions(self) -> str:
        """Helpers, constants, prototypes and bodies of every translated function."""
        parts = []
        helpers = HELPERS_F if self.real == "float" else HELPERS_D
        for h in sorted(self.helpers):
            parts.append(helpers[h])
        parts.extend(self.constants.values())
        protos = [self.signature(f) + ";" for f in self.order]
        parts.append("\n".join(protos))
        for f in self.order:
            parts.append(f"/* {f.source} */\n{self.signature(f)}\n{{\n"
                         + "\n".join(f.body) + "\n}")
        return "\n\n".join(parts)


def _type_key(t: Any) -> Any:
    if isinstance(t, Record):
        return ("rec", t.dtype.descr.__repr__())
    return t


HELPERS_D = {
    "floordiv": "static int64_t qd_floordiv(int64_t a, int64_t b)\n{\n"
                "    int64_t q = a / b;\n    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1"
                " : q;\n}",
    "mod": "static int64_t qd_mod(int64_t a, int64_t b)\n{\n    int64_t r = a % b;\n"
           "    return (r != 0 && ((r < 0) != (b < 0))) ? r + b : r;\n}",
    "fmod": "static double qd_fmod(double a, double b)\n{\n    double r = fmod(a, b);\n"
            "    return (r != 0.0 && ((r < 0.0) != (b < 0.0))) ? r + b : r;\n}",
    "powi": "static double qd_powi(double x, int64_t n)\n{\n    double r = 1.0;\n"
            "    int64_t m = n < 0 ? -n : n;\n    while (m) {\n        if (m & 1) {\n"
            "            r *= x;\n        }\n        x *= x;\n        m >>= 1;\n    }\n"
            "    return n < 0 ? 1.0 / r : r;\n}",
    "max": "static double qd_max(double a, double b)\n{\n    return b > a ? b : a;\n}",
    "min": "static double qd_min(double a, double b)\n{\n    return b < a ? b : a;\n}",
    "imax": "static int64_t qd_imax(int64_t a, int64_t b)\n{\n    return b > a ? b : a;\n}",
    "imin": "static int64_t qd_imin(int64_t a, int64_t b)\n{\n    return b < a ? b : a;\n}",
}
HELPERS_F = {k: v.replace("double", "float").replace("0.0", "0.0f").replace("1.0", "1.0f")
             .replace("fmod(", "fmodf(").replace("qd_fmodf(", "qd_fmod(")
             for k, v in HELPERS_D.items()}


class _FunctionBody:
    """The translation of one function body for one set of argument types."""

    def __init__(self, tr: Translator, py: Any, fdef: ast.FunctionDef, env: dict, arg_types,
                 c_fn: str) -> None:
        self.tr = tr
        self.py = py
        self.fdef = fdef
        self.env = env
        self.c_fn = c_fn
        self.line0 = inspect.getsourcelines(py)[1] - 1
        sig = inspect.signature(py)
        names = list(sig.parameters)
        if len(arg_types) > len(names):
            raise self.error(fdef, f"{len(arg_types)} arguments for {len(names)} parameters")
        self.params = list(zip(names, arg_types, strict=False))
        self.locals: dict[str, Any] = {}
        self.returns: Any = None
        self.lines: list[str] = []
        self.depth = 1
        self.temps = 0
        self.owned: set[str] = set()

    def error(self, node: ast.AST, message: str) -> TranslationError:
        line = self.line0 + getattr(node, "lineno", 1)
        path = inspect.getsourcefile(self.py)
        return TranslationError(f"{path}:{line}: {self.py.__qualname__}: {message}")

    # -- driver --------------------------------------------------------------------------------
    def translate(self) -> Function:
        for _ in range(4):  # until the local types settle
            self.lines = []
            self.depth = 1
            self.temps = 0
            known = dict(self.locals)
            self.block(self.fdef.body)
            if self.locals == known:
                break
        else:
            raise self.error(self.fdef, "the types of its locals do not settle")
        decls = []
        for name, t in self.locals.items():
            if name in self.owned:
                decls.append(f"    {self.tr.elem_c(t.kind)} {c_name(name)}[{t.size}] = {{0}};")
            elif isinstance(t, Scalar):
                decls.append(f"    {self.tr.scalar_c(t)} {c_name(name)} = 0;")
            elif isinstance(t, Array):
                decls.append(f"    {self.tr.elem_c(t.kind)} *{c_name(name)} = 0;")
            elif isinstance(t, Record):
                decls.append(f"    {self.tr.structs.name(t.dtype)} *{c_name(name)} = 0;")
        voids = [f"    (void){c_name(n)};" for n, _ in self.params]
        voids += [f"    (void){c_name(n)};" for n in self.locals]
        params = [(n, t) for n, t in self.params]
        return Function(self.c_fn, params, self.returns, decls + voids + self.lines,
                        f"{self.py.__module__}.{self.py.__qualname__}")

    def emit(self, text: str) -> None:
        self.lines.append("    " * self.depth + text)

    def block(self, stmts: list[ast.stmt]) -> None:
        for s in stmts:
            self.statement(s)

    # -- statements ----------------------------------------------------------------------------
    def statement(self, s: ast.stmt) -> None:
        if isinstance(s, ast.Expr):
            if isinstance(s.value, ast.Constant) and isinstance(s.value.value, str):
                return  # a docstring
            v = self.expr(s.value)
            if v.c:
                self.emit(f"{v.c};")
            return
        if isinstance(s, ast.Pass):
            return
        if isinstance(s, ast.Assign):
            if len(s.targets) != 1:
                raise self.error(s, "chained assignment")
            self.assign(s.targets[0], s.value, s)
            return
        if isinstance(s, ast.AnnAssign) and s.value is not None:
            self.assign(s.target, s.value, s)
            return
        if isinstance(s, ast.AugAssign):
            op = ast.BinOp(left=_load(s.target), op=s.op, right=s.value)
            ast.copy_location(op, s)
            self.assign(s.target, op, s)
            return
        if isinstance(s, ast.If):
            const = self.const_test(s.test)
            if const is not None:
                self.block(s.body if const else s.orelse)
                return
            test = self.expr(s.test)
            self.emit(f"if ({test.c}) {{")
            self.nested(s.body)
            if s.orelse:
                self.emit("} else {")
                self.nested(s.orelse)
            self.emit("}")
            return
        if isinstance(s, ast.For):
            self.for_loop(s)
            return
        if isinstance(s, ast.While):
            if s.orelse:
                raise self.error(s, "while ... else")
            test = self.expr(s.test)
            self.emit(f"while ({test.c}) {{")
            self.nested(s.body)
            self.emit("}")
            return
        if isinstance(s, ast.Break):
            self.emit("break;")
            return
        if isinstance(s, ast.Continue):
            self.emit("continue;")
            return
        if isinstance(s, ast.Return):
            self.ret(s)
            return
        raise self.error(s, f"statement {type(s).__name__} does not translate to C")

    def nested(self, stmts: list[ast.stmt]) -> None:
        self.depth += 1
        self.block(stmts)
        self.depth -= 1

    def ret(self, s: ast.Return) -> None:
        if s.value is None:
            self.emit("return;")
            return
        if isinstance(s.value, ast.Tuple):
            vals = [self.expr(e) for e in s.value.elts]
            t = TupleOf(tuple(self.scalar_type(v, s) for v in vals))
            self.returns = t if self.returns is None else TupleOf(tuple(
                unify(a, b) for a, b in zip(self.returns.items, t.items, strict=True)))
            for i, v in enumerate(vals):
                self.emit(f"*ret{i} = {v.c};")
            self.emit("return;")
            return
        v = self.expr(s.value)
        t = self.scalar_type(v, s)
        self.returns = t if self.returns is None else unify(self.returns, t)
        self.emit(f"return {self.cast(v, self.returns)};")

    def scalar_type(self, v: Value, node: ast.AST) -> Scalar:
        if not isinstance(v.type, Scalar):
            raise self.error(node, "only numbers can be returned")
        return REAL if v.type.kind == "f" else INT

    def cast(self, v: Value, t: Scalar) -> str:
        if t.kind == "f" and v.type.kind != "f":
            return f"({self.tr.real})({v.c})"
        return v.c

    def for_loop(self, s: ast.For) -> None:
        if s.orelse:
            raise self.error(s, "for ... else")
        if isinstance(s.iter, ast.Tuple):
            self.unrolled(s)
            return
        if not (isinstance(s.iter, ast.Call) and isinstance(s.iter.func, ast.Name)
                and s.iter.func.id == "range" and isinstance(s.target, ast.Name)):
            raise self.error(s, "only 'for name in range(...)' and loops over a literal "
                                "tuple translate")
        args = [self.expr(a) for a in s.iter.args]
        for a in args:
            if a.type.kind == "f":
                raise self.error(s, "range of a float")
        if len(args) == 1:
            start, stop, step = Value("0", INT, 0), args[0], Value("1", INT, 1)
        elif len(args) == 2:
            (start, stop), step = args, Value("1", INT, 1)
        elif len(args) == 3:
            start, stop, step = args
        else:
            raise self.error(s, "range takes 1 to 3 arguments")
        if step.const is None:
            raise self.error(s, "range with a step that is not a constant")
        var = s.target.id
        self.set_local(var, INT, s)
        v = c_name(var)
        cmp = "<" if step.const > 0 else ">"
        self.emit(f"for ({v} = {start.c}; {v} {cmp} {stop.c}; {v} += {step.c}) {{")
        self.nested(s.body)
        self.emit("}")

    def unrolled(self, s: ast.For) -> None:
        """``for target in (a, b, ...)``: the body once per item, in its own C block."""
        for sub in ast.walk(ast.Module(body=s.body, type_ignores=[])):
            if isinstance(sub, ast.Break | ast.Continue):
                raise self.error(sub, "break or continue in a loop over a literal tuple")
        for item in s.iter.elts:
            self.emit("{")
            self.depth += 1
            self.assign(s.target, item, s)
            self.block(s.body)
            self.depth -= 1
            self.emit("}")

    def set_local(self, name: str, t: Any, node: ast.AST) -> None:
        if any(name == p for p, _ in self.params):
            ptype = dict(self.params)[name]
            if isinstance(ptype, Scalar) and isinstance(t, Scalar):
                if ptype.kind != "f" and t.kind == "f":
                    raise self.error(node, f"the int parameter {name} gets a float")
                return
            if ptype != t:
                raise self.error(node, f"parameter {name} is assigned another type")
            return
        if isinstance(t, Scalar) and t.kind == "b":
            t = INT
        if name in self.locals:
            old = self.locals[name]
            if isinstance(old, Array | Record) or isinstance(t, Array | Record):
                if old != t:
                    raise self.error(node, f"{name} is assigned views of different shapes")
            else:
                self.locals[name] = unify(old, t)
        else:
            self.locals[name] = t

    def local_type(self, name: str) -> Any:
        for p, t in self.params:
            if p == name:
                return t
        return self.locals.get(name)

    def assign(self, target: ast.expr, value: ast.expr, node: ast.AST) -> None:
        if isinstance(target, ast.Tuple):
            if isinstance(value, ast.Tuple):
                if len(value.elts) != len(target.elts):
                    raise self.error(node, "unpacking of unequal lengths")
                vals = [self.expr(v) for v in value.elts]
                for t, v in zip(target.elts, vals, strict=True):
                    self.store(t, v, node)
                return
            if isinstance(value, ast.Call):
                self.tuple_call(target, value, node)
                return
            raise self.error(node, "unpacking of something other than a tuple or a call")
        if isinstance(target, ast.Name) and isinstance(value, ast.Tuple):
            vals = [self.expr(v) for v in value.elts]
            kind = "f" if any(_num(v.type, node, self).kind == "f" for v in vals) else "i"
            t = Array(kind, (len(vals),))
            if target.id in self.locals and self.locals[target.id] != t:
                raise self.error(node, f"{target.id} holds values of two types")
            self.locals[target.id] = t
            self.owned.add(target.id)
            for k, v in enumerate(vals):
                self.emit(f"{c_name(target.id)}[{k}] = "
                          f"{self.cast(v, REAL) if kind == 'f' else v.c};")
            return
        if isinstance(target, ast.Name) and isinstance(value, ast.Call) and not (
                isinstance(value.func, ast.Name) and value.func.id in BUILTINS):
            callee = self.expr(value.func)
            if isinstance(callee.type, tuple) and callee.type[0] == "object":
                func, args = self.call_target(value)
                if isinstance(func.returns, TupleOf):
                    self.tuple_into_array(target.id, func, args, node)
                    return
        self.store(target, self.expr(value), node)

    def tuple_into_array(self, name: str, func: Function, args: list[str],
                         node: ast.AST) -> None:
        """``name = f(...)`` of a tuple-returning f: a local C array the call fills."""
        kinds = {t.kind for t in func.returns.items}
        t = Array("f" if "f" in kinds else "i", (len(func.returns.items),))
        if name in self.locals and self.locals[name] != t:
            raise self.error(node, f"{name} holds values of two types")
        self.locals[name] = t
        self.owned.add(name)
        outs = ", ".join(f"&{c_name(name)}[{k}]" for k in range(len(func.returns.items)))
        self.emit(f"{func.name}({', '.join([*args, outs])});")

    def store(self, target: ast.expr, v: Value, node: ast.AST) -> None:
        if isinstance(target, ast.Name):
            if isinstance(v.type, TupleOf):
                raise self.error(node, "a tuple kept in one name")
            self.set_local(target.id, v.type, node)
            t = self.local_type(target.id)
            rhs = self.cast(v, t) if isinstance(t, Scalar) else v.c
            self.emit(f"{c_name(target.id)} = {rhs};")
            return
        if isinstance(target, ast.Subscript):
            place = self.subscript(target)
            if isinstance(place.type, Scalar):
                rhs = self.cast(v, REAL) if place.type.kind == "f" else v.c
                self.emit(f"{place.c} = {rhs};")
                return
            if isinstance(place.type, Array):
                self.fill(place, v, node)
                return
            raise self.error(node, "assignment to a record")
        raise self.error(node, f"assignment to {type(target).__name__}")

    def fill(self, place: Value, v: Value, node: ast.AST) -> None:
        """``a[...] = v`` for a whole view: a scalar broadcast or an equal-shaped array."""
        n = place.type.size
        i = self.fresh_index()
        if isinstance(v.type, Scalar):
            rhs = self.cast(v, REAL) if place.type.kind == "f" else v.c
            self.emit(f"for ({i} = 0; {i} < {n}; {i}++) {{")
            self.emit(f"    ({place.c})[{i}] = {rhs};")
            self.emit("}")
            return
        if isinstance(v.type, Array) and v.type.size == n:
            self.emit(f"for ({i} = 0; {i} < {n}; {i}++) {{")
            self.emit(f"    ({place.c})[{i}] = ({v.c})[{i}];")
            self.emit("}")
            return
        raise self.error(node, "assignment of arrays of different sizes")

    def fresh_index(self) -> str:
        name = f"qd_i{self.temps}"
        self.temps += 1
        self.locals[name] = INT
        return name

    def tuple_call(self, target: ast.Tuple, call: ast.Call, node: ast.AST) -> None:
        func, args = self.call_target(call)
        if not isinstance(func.returns, TupleOf):
            raise self.error(node, f"{func.name} does not return a tuple")
        if len(func.returns.items) != len(target.elts):
            raise self.error(node, "unpacking of unequal lengths")
        temps = []
        for k, t in enumerate(func.returns.items):
            name = f"qd_r{k}_{id(call) % 100000}"
            self.locals[name] = t
            temps.append(name)
        call_args = ", ".join([*args, *(f"&{t}" for t in temps)])
        self.emit(f"{func.name}({call_args});")
        for elt, tmp, t in zip(target.elts, temps, func.returns.items, strict=True):
            self.store(elt, Value(tmp, t), node)

    # -- expressions ---------------------------------------------------------------------------
    def const_test(self, node: ast.expr) -> bool | None:
        """The truth of a test whose value is a module constant, else None."""
        try:
            v = self.expr(node)
        except TranslationError:
            return None
        if v.const is not None and isinstance(v.const, bool | int | float | np.bool_):
            return bool(v.const)
        return None

    def expr(self, node: ast.expr) -> Value:
        if isinstance(node, ast.Constant):
            return self.constant(node.value, node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.Attribute):
            return self.attribute(node)
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.UnaryOp):
            v = self.expr(node.operand)
            if isinstance(node.op, ast.USub):
                const = -v.const if v.const is not None else None
                return Value(f"(-{v.c})", REAL if v.type.kind == "f" else INT, const)
            if isinstance(node.op, ast.UAdd):
                return v
            if isinstance(node.op, ast.Not):
                const = (not v.const) if v.const is not None else None
                return Value(f"(!{v.c})", BOOL, const)
            raise self.error(node, "operator ~")
        if isinstance(node, ast.BoolOp):
            vals = [self.expr(v) for v in node.values]
            op = " && " if isinstance(node.op, ast.And) else " || "
            consts = [v.const for v in vals]
            const = None
            if all(c is not None for c in consts):
                const = all(consts) if isinstance(node.op, ast.And) else any(consts)
            return Value("(" + op.join(v.c for v in vals) + ")", BOOL, const)
        if isinstance(node, ast.Compare):
            return self.compare(node)
        if isinstance(node, ast.IfExp):
            const = self.const_test(node.test)
            if const is not None:
                return self.expr(node.body if const else node.orelse)
            test, a, b = self.expr(node.test), self.expr(node.body), self.expr(node.orelse)
            t = unify(_num(a.type, node, self), _num(b.type, node, self))
            return Value(f"({test.c} ? {self.cast(a, t)} : {self.cast(b, t)})", t)
        if isinstance(node, ast.Subscript):
            return self.subscript(node)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.error(node, f"expression {type(node).__name__} does not translate to C")

    def constant(self, value: Any, node: ast.AST) -> Value:
        if isinstance(value, bool | np.bool_):
            return Value("1" if value else "0", BOOL, bool(value))
        if isinstance(value, int | np.integer):
            return Value(f"INT64_C({int(value)})" if abs(int(value)) > 2**31 - 1
                         else str(int(value)), INT, int(value))
        if isinstance(value, float | np.floating):
            return Value(self.tr.real_literal(float(value)), REAL, float(value))
        raise self.error(node, f"constant {value!r}")

    def name(self, node: ast.Name) -> Value:
        t = self.local_type(node.id)
        if t is not None:
            return Value(c_name(node.id), t)
        if node.id in self.env:
            return self.global_value(node.id, self.env[node.id], node)
        if node.id in ("True", "False"):
            return self.constant(node.id == "True", node)
        raise self.error(node, f"name {node.id} is not defined")

    def global_value(self, name: str, obj: Any, node: ast.AST) -> Value:
        if isinstance(obj, bool | int | float | np.bool_ | np.integer | np.floating):
            return self.constant(obj, node)
        if isinstance(obj, tuple) and all(isinstance(v, int | float) and not isinstance(
                v, bool) for v in obj):
            kind = "f" if any(isinstance(v, float) for v in obj) else "i"
            cname = f"{self.tr.prefix}{self.py.__module__.rsplit('.', 1)[-1]}_{name}"
            if cname not in self.tr.constants:
                items = ", ".join(self.tr.real_literal(v) if kind == "f" else str(v)
                                  for v in obj)
                self.tr.constants[cname] = (f"static const {self.tr.elem_c(kind)} "
                                            f"{cname}[{len(obj)}] = {{{items}}};")
            return Value(cname, Array(kind, (len(obj),)), obj)
        if isinstance(obj, types.ModuleType):
            return Value("", ("module", obj))
        return Value("", ("object", obj))

    def attribute(self, node: ast.Attribute) -> Value:
        base = self.expr(node.value)
        if isinstance(base.type, tuple) and base.type[0] == "module":
            mod = base.type[1]
            if mod is math or mod is np:
                special = {"pi": math.pi, "e": math.e, "inf": math.inf, "nan": math.nan}
                if node.attr in special:
                    return self.constant(special[node.attr], node)
                return Value("", ("math", node.attr))
            if not hasattr(mod, node.attr):
                raise self.error(node, f"module {mod.__name__} has no {node.attr}")
            return self.global_value(node.attr, getattr(mod, node.attr), node)
        if isinstance(base.type, tuple) and base.type[0] == "object":
            obj = getattr(base.type[1], node.attr, None)
            if obj is None:
                raise self.error(node, f"{node.attr} of {base.type[1]!r}")
            return self.global_value(node.attr, obj, node)
        if isinstance(base.type, Array) and node.attr == "shape":
            return Value("", ("shape", base.type.shape), base.type.shape)
        raise self.error(node, f"attribute {node.attr}")

    def binop(self, node: ast.BinOp) -> Value:
        a, b = self.expr(node.left), self.expr(node.right)
        ta, tb = _num(a.type, node, self), _num(b.type, node, self)
        const = None
        if a.const is not None and b.const is not None and not isinstance(a.const, tuple):
            try:
                const = _PY_OPS[type(node.op)](a.const, b.const)
            except (ZeroDivisionError, KeyError, TypeError, OverflowError):
                const = None
        op = type(node.op)
        ints = ta.kind != "f" and tb.kind != "f"
        if const is not None and isinstance(const, int | float) and not isinstance(
                const, bool):
            return self.constant(const, node)
        if op is ast.Div:
            return Value(f"(({self.tr.real})({a.c}) / ({self.tr.real})({b.c}))"
                         if ints else f"({a.c} / {b.c})", REAL)
        if op is ast.FloorDiv:
            if ints:
                self.tr.helpers.add("floordiv")
                return Value(f"qd_floordiv({a.c}, {b.c})", INT)
            return Value(f"{self.tr.math_name('floor')}({a.c} / {b.c})", REAL)
        if op is ast.Mod:
            if ints:
                self.tr.helpers.add("mod")
                return Value(f"qd_mod({a.c}, {b.c})", INT)
            self.tr.helpers.add("fmod")
            return Value(f"qd_fmod({self.cast(a, REAL)}, {self.cast(b, REAL)})", REAL)
        if op is ast.Pow:
            if tb.kind != "f":
                if ints:
                    raise self.error(node, "int ** int")
                self.tr.helpers.add("powi")
                return Value(f"qd_powi({a.c}, {b.c})", REAL)
            return Value(f"{self.tr.math_name('pow')}({self.cast(a, REAL)}, {b.c})", REAL)
        sym = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.BitAnd: "&", ast.BitOr: "|",
               ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>"}.get(op)
        if sym is None:
            raise self.error(node, f"operator {op.__name__}")
        if sym in "&|^" and not ints:
            raise self.error(node, "bitwise operation on a float")
        t = INT if ints else REAL
        if sym in "&|^" and ta.kind == "b" and tb.kind == "b":
            t = BOOL
        return Value(f"({a.c} {sym} {b.c})", t)

    def compare(self, node: ast.Compare) -> Value:
        parts = []
        left = self.expr(node.left)
        consts = []
        for op, right_node in zip(node.ops, node.comparators, strict=True):
            right = self.expr(right_node)
            sym = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==",
                   ast.NotEq: "!="}.get(type(op))
            if sym is None:
                raise self.error(node, f"comparison {type(op).__name__}")
            parts.append(f"({left.c} {sym} {right.c})")
            if left.const is not None and right.const is not None:
                consts.append(_PY_CMP[sym](left.const, right.const))
            else:
                consts.append(None)
            left = right
        const = all(consts) if all(c is not None for c in consts) else None
        return Value("(" + " && ".join(parts) + ")", BOOL, const)

    def subscript(self, node: ast.Subscript) -> Value:
        base = self.expr(node.value)
        index = node.slice
        if isinstance(base.type, Record):
            if not (isinstance(index, ast.Constant) and isinstance(index.value, str)):
                raise self.error(node, "a record is indexed by a field name")
            return self.field(base, index.value, node)
        if isinstance(base.type, tuple) and base.type[0] == "shape":
            k = self.expr(index)
            if k.const is None:
                raise self.error(node, "shape index must be a constant")
            return self.constant(base.type[1][k.const], node)
        if not isinstance(base.type, Array):
            raise self.error(node, "subscript of something that is not an array or record")
        items = list(index.elts) if isinstance(index, ast.Tuple) else [index]
        shape = base.type.shape
        if len(items) > len(shape):
            raise self.error(node, f"{len(items)} indices for {len(shape)} dimensions")
        strides = [int(np.prod(shape[k + 1:])) for k in range(len(shape))]
        offset_terms: list[str] = []
        const_offset = 0
        out_shape: list[int] = []
        for k, item in enumerate(items):
            if isinstance(item, ast.Slice):
                if item.step is not None:
                    raise self.error(node, "slices with a step")
                lo = 0 if item.lower is None else self.expr(item.lower).const
                hi = shape[k] if item.upper is None else self.expr(item.upper).const
                if lo is None or hi is None:
                    raise self.error(node, "slice bounds must be constants")
                const_offset += lo * strides[k]
                out_shape.append(hi - lo)
                if out_shape and len(out_shape) > 1:
                    raise self.error(node, "more than one slice in an index")
                continue
            if out_shape:
                raise self.error(node, "an index after a slice")
            v = self.expr(item)
            if v.type.kind == "f":
                raise self.error(node, "a float index")
            if v.const is not None and base.const is not None and len(shape) == 1:
                return self.constant(base.const[v.const], node)
            if v.const is not None:
                const_offset += v.const * strides[k]
            else:
                offset_terms.append(f"({v.c}) * {strides[k]}" if strides[k] != 1 else v.c)
        out_shape += list(shape[len(items):])
        offset = " + ".join([*offset_terms, *([str(const_offset)] if const_offset else [])])
        if not out_shape:  # an element
            return Value(f"({base.c})[{offset or '0'}]",
                         REAL if base.type.kind == "f" else INT)
        return Value(f"(({base.c}) + {offset})" if offset else base.c,
                     Array(base.type.kind, tuple(out_shape)))

    def field(self, rec: Value, name: str, node: ast.AST) -> Value:
        dt = rec.type.dtype
        if name not in (dt.names or ()):
            raise self.error(node, f"record has no field {name!r}")
        sub = dt.fields[name][0]
        base = sub.subdtype[0] if sub.subdtype is not None else sub
        access = f"{rec.c}->{c_name(name)}"
        if base.names is not None:
            if sub.shape:
                raise self.error(node, "arrays of records")
            self.tr.structs.name(base)
            return Value(f"(&{access})", Record(base))
        kind = kind_of_dtype(base)
        if sub.shape:
            return Value(f"(({self.tr.elem_c(kind)} *){access})", Array(kind, sub.shape))
        return Value(access, REAL if kind == "f" else INT)

    # -- calls ---------------------------------------------------------------------------------
    def call_target(self, node: ast.Call) -> tuple[Function, list[str]]:
        callee = self.expr(node.func)
        if not (isinstance(callee.type, tuple) and callee.type[0] == "object"):
            raise self.error(node, "call of something that is not a compiled function")
        fn = callee.type[1]
        py = getattr(fn, "py_func", None)
        if py is None:
            raise self.error(node, f"{getattr(fn, '__name__', fn)!r} is not a compiled "
                                   f"(numba) function of quadeso")
        sig = inspect.signature(py)
        names = list(sig.parameters)
        bound: dict[str, ast.expr] = dict(zip(names, node.args, strict=False))
        for kw in node.keywords:
            bound[kw.arg] = kw.value
        values, types_ = [], []
        for pname in names:
            if pname in bound:
                v = self.expr(bound[pname])
            else:
                default = sig.parameters[pname].default
                if default is inspect.Parameter.empty:
                    raise self.error(node, f"argument {pname} of {py.__name__} missing")
                v = self.constant(default, node)
            t = v.type
            if isinstance(t, Scalar) and t.kind == "b":
                t = INT
            values.append(v)
            types_.append(t)
        func = self.tr.function(fn, types_)
        args = []
        for v, (_, t) in zip(values, func.params, strict=True):
            args.append(self.cast(v, t) if isinstance(t, Scalar) else v.c)
        return func, args

    def call(self, node: ast.Call) -> Value:
        if isinstance(node.func, ast.Name) and node.func.id in BUILTINS:
            return self.builtin(node.func.id, node)
        callee = self.expr(node.func)
        if isinstance(callee.type, tuple) and callee.type[0] == "math":
            return self.math_call(callee.type[1], node)
        func, args = self.call_target(node)
        if isinstance(func.returns, TupleOf):
            raise self.error(node, f"{func.name} returns a tuple: unpack it into names")
        text = f"{func.name}({', '.join(args)})"
        if func.returns is None:
            return Value(text, None)
        return Value(text, func.returns)

    def builtin(self, name: str, node: ast.Call) -> Value:
        args = [self.expr(a) for a in node.args]
        if name == "abs":
            (a,) = args
            if a.type.kind == "f":
                return Value(f"{self.tr.math_name('fabs')}({a.c})", REAL)
            return Value(f"(({a.c}) < 0 ? -({a.c}) : ({a.c}))", INT)
        if name in ("min", "max"):
            if len(args) < 2:
                raise self.error(node, f"{name} of one argument")
            t = REAL if any(a.type.kind == "f" for a in args) else INT
            helper = name if t.kind == "f" else "i" + name
            self.tr.helpers.add(helper)
            out = args[0]
            text = self.cast(out, t)
            for a in args[1:]:
                text = f"qd_{helper}({text}, {self.cast(a, t)})"
            return Value(text, t)
        if name == "float":
            (a,) = args
            return Value(self.cast(a, REAL), REAL, None if a.const is None else float(a.const))
        if name == "int":
            (a,) = args
            return Value(f"((int64_t)({a.c}))", INT)
        if name == "bool":
            (a,) = args
            return Value(f"(({a.c}) != 0)", BOOL)
        if name == "len":
            (a,) = args
            if not isinstance(a.type, Array):
                raise self.error(node, "len of a non-array")
            return self.constant(a.type.shape[0], node)
        raise self.error(node, f"{name}(...) outside a for loop")

    def math_call(self, name: str, node: ast.Call) -> Value:
        args = [self.expr(a) for a in node.args]
        if name in PREDICATES:
            (a,) = args
            return Value(f"{PREDICATES[name]}({self.cast(a, REAL)})", BOOL)
        if name == "abs":
            name = "fabs"
        if name not in MATH_FUNCTIONS:
            raise self.error(node, f"math.{name} has no C form here")
        return Value(f"{self.tr.math_name(name)}("
                     + ", ".join(self.cast(a, REAL) for a in args) + ")", REAL)


def _num(t: Any, node: ast.AST, body: _FunctionBody) -> Scalar:
    if not isinstance(t, Scalar):
        raise body.error(node, f"arithmetic on {t}")
    return t


def _load(target: ast.expr) -> ast.expr:
    node = ast.parse(ast.unparse(target), mode="eval").body
    return ast.copy_location(node, target)


_PY_OPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
           ast.FloorDiv: lambda a, b: a // b, ast.Mod: lambda a, b: a % b,
           ast.Pow: lambda a, b: a ** b}
_PY_CMP = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
           ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b}


__all__ = ["Array", "Record", "Scalar", "Structs", "TranslationError", "Translator", "c_name"]
