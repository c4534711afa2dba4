"""MuJoCo's fatal errors for calls by address (the period kernel's `mj_step`), reported as the Python bindings
report them: `mujoco.FatalError` with MuJoCo's message, not the end of the process.

MuJoCo reports a fatal error (e.g. "mj_stackAlloc: out of memory" in a contact-heavy scene whose arena is too
small) through its log handler, which must not return (mujoco.h: "mju_error ... does not return to caller").
The Python bindings (python/mujoco/errors.h) install a thread-local handler around every call
(`_mjPRIVATE_setTlsLogHandler`) that `longjmp`s back to a `setjmp` taken just before the call, and raise
FatalError. A call by address from compiled code has no such handler: MuJoCo's default one prints the message and
exits the process. So the kernel calls MuJoCo through `guarded_call` here, the bindings' pattern in a few lines of
LLVM IR (JIT-compiled once per process with llvmlite, which numba already uses): install the handler, `setjmp`,
call `f(m, d)`, restore the previous handler; the handler forwards warnings and info to the handler that was
active (so MuJoCo's warnings print and count as before) and, on an error, copies the message and `longjmp`s back;
`guarded_call` then returns 1 and the caller stops and raises.

The jump buffer and message are process globals: the kernel holds the GIL while it runs (it is not `nogil`), so
only one thread is ever inside a guarded call.
"""
from __future__ import annotations

import ctypes
import os

import mujoco

_STATE: dict = {}
MJ_LOG_ERROR = 3  # mjtLogLevel (mjtype.h)
# mjLogMessage (mjtype.h): int level, int topic, char subject[1024], const char* body, const char* func, ...
_SUBJECT_OFFSET, _SUBJECT_LEN, _FUNC_OFFSET = 8, 1024, 8 + 1024 + 8


def _lib() -> ctypes.CDLL:
    path = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
    if not os.path.exists(path):
        raise RuntimeError(f"{path} not found beside the mujoco package")
    return ctypes.CDLL(path)


def _build() -> dict:
    import llvmlite.binding as llvm
    from llvmlite import ir

    libc, mj = ctypes.CDLL(None), _lib()

    def addr(lib, name):
        return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value

    i8p, i32, i64 = ir.IntType(8).as_pointer(), ir.IntType(32), ir.IntType(64)
    void = ir.VoidType()
    handler_t = ir.FunctionType(void, [i8p])
    mod = ir.Module(name="mj_guard")
    mod.triple = llvm.get_process_triple()
    jmp_buf = ir.GlobalVariable(mod, ir.ArrayType(i64, 64), "jmp_buf")  # glibc x86-64 needs 25 words
    jmp_buf.initializer = ir.Constant(jmp_buf.type.pointee, None)
    jmp_buf.align = 16
    message = ir.GlobalVariable(mod, ir.ArrayType(ir.IntType(8), _SUBJECT_LEN), "message")
    message.initializer = ir.Constant(message.type.pointee, None)
    text = bytearray(b"%s: %s\0")
    fmt = ir.GlobalVariable(mod, ir.ArrayType(ir.IntType(8), len(text)), "format")
    fmt.initializer = ir.Constant(fmt.type.pointee, text)
    fmt.global_constant = True
    forward = ir.GlobalVariable(mod, handler_t.as_pointer(), "forward")
    forward.initializer = ir.Constant(forward.type.pointee, None)

    def const_fn(builder, address, fnty):
        return builder.inttoptr(ir.Constant(i64, address), fnty.as_pointer())

    # the log handler
    handler = ir.Function(mod, handler_t, "handler")
    b = ir.IRBuilder(handler.append_basic_block("entry"))
    level = b.load(b.bitcast(handler.args[0], i32.as_pointer()))
    with b.if_else(b.icmp_signed("==", level, ir.Constant(i32, MJ_LOG_ERROR))) as (error, other):
        with error:  # the message as the bindings format it: "func: subject", or the subject
            subject = b.gep(handler.args[0], [ir.Constant(i64, _SUBJECT_OFFSET)])
            func = b.load(b.bitcast(b.gep(handler.args[0], [ir.Constant(i64, _FUNC_OFFSET)]), i8p.as_pointer()))
            with b.if_else(b.icmp_unsigned("==", func, ir.Constant(i8p, None))) as (no_func, with_func):
                with no_func:
                    memcpy = const_fn(b, addr(libc, "memcpy"), ir.FunctionType(i8p, [i8p, i8p, i64]))
                    b.call(memcpy, [b.bitcast(message, i8p), subject, ir.Constant(i64, _SUBJECT_LEN)])
                with with_func:
                    snprintf = const_fn(b, addr(libc, "snprintf"), ir.FunctionType(i32, [i8p, i64, i8p], var_arg=True))
                    b.call(snprintf, [b.bitcast(message, i8p), ir.Constant(i64, _SUBJECT_LEN),
                                      b.bitcast(fmt, i8p), func, subject])
            longjmp = const_fn(b, addr(libc, "longjmp"), ir.FunctionType(void, [i8p, i32]))
            b.call(longjmp, [b.bitcast(jmp_buf, i8p), ir.Constant(i32, 1)])
            b.unreachable()
        with other:
            fwd = b.load(forward)
            with b.if_then(b.not_(b.icmp_unsigned("==", fwd, ir.Constant(fwd.type, None)))):
                b.call(fwd, [handler.args[0]])
    b.ret_void()

    # guarded_call(f, m, d): 0 after f(m, d) returned, 1 after MuJoCo reported an error inside it
    guarded = ir.Function(mod, ir.FunctionType(i32, [i64, i64, i64]), "guarded_call")
    b = ir.IRBuilder(guarded.append_basic_block("entry"))
    set_tls = const_fn(b, addr(mj, "_mjPRIVATE_setTlsLogHandler"),
                       ir.FunctionType(handler_t.as_pointer(), [handler_t.as_pointer()]))
    get_global = const_fn(b, addr(mj, "_mjPRIVATE_getGlobalLogHandler"), ir.FunctionType(handler_t.as_pointer(), []))
    prev = b.call(set_tls, [handler])
    old_forward = b.load(forward)
    is_null = b.icmp_unsigned("==", prev, ir.Constant(prev.type, None))
    b.store(b.select(is_null, b.call(get_global, []), prev), forward)
    # declared (returns_twice: the compiler keeps what must survive the second return), resolved to glibc's
    setjmp = ir.Function(mod, ir.FunctionType(i32, [i8p]), "dragon_mj_guard_setjmp")
    setjmp.attributes.add("returns_twice")
    llvm.add_symbol("dragon_mj_guard_setjmp", addr(libc, "_setjmp"))
    jumped = b.call(setjmp, [b.bitcast(jmp_buf, i8p)])
    with b.if_then(b.icmp_signed("==", jumped, ir.Constant(i32, 0))):
        fn = b.inttoptr(guarded.args[0], ir.FunctionType(void, [i8p, i8p]).as_pointer())
        b.call(fn, [b.inttoptr(guarded.args[1], i8p), b.inttoptr(guarded.args[2], i8p)])
    b.store(old_forward, forward)
    b.call(set_tls, [prev])
    b.ret(b.select(b.icmp_signed("==", jumped, ir.Constant(i32, 0)), ir.Constant(i32, 0), ir.Constant(i32, 1)))

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    parsed = llvm.parse_assembly(str(mod))
    parsed.verify()
    engine = llvm.create_mcjit_compiler(parsed, llvm.Target.from_default_triple().create_target_machine())
    engine.finalize_object()
    return {"engine": engine, "module": parsed, "call": engine.get_function_address("guarded_call"),
            "message": engine.get_global_value_address("message")}


def guarded_call_address() -> int:
    """Address of `int32 guarded_call(int64 f, int64 m, int64 d)` (built on first use)."""
    if not _STATE:
        _STATE.update(_build())
    return _STATE["call"]


def last_error() -> str:
    """MuJoCo's message of the last error a guarded call stopped at."""
    if not _STATE:
        return ""
    return ctypes.string_at(_STATE["message"], _SUBJECT_LEN).split(b"\0", 1)[0].decode(errors="replace")
