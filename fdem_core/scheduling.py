"""Scheduling of the driver's parallel loops: equal shares, and work stealing at the end.

Numba's ``prange`` deals an iteration range out in one equal share per thread, fixed before the
loop starts (the OpenMP layer runs a static ``omp for``; ``numba.set_parallel_chunksize`` makes
more shares, still dealt out statically), and the loop lasts as long as its slowest thread. On
a shared machine one core is often slowed for a while (another process, the hypervisor, memory
traffic of a neighbour): at 1e5 quads on 2 threads the in-driver clock showed one thread of the
element loop busy 64 ns per quad-step and the other 47, the loop lasting the 64.

Handing out the items one by one from a shared counter (OpenMP's ``schedule(dynamic)``)
balances the threads, but then they work side by side on neighbouring items instead of each on
its own long run of memory: on a quiet machine that cost 2-20 % per loop (the element parts,
the contact blocks, the node loops), 3-9 % of the step (biaxial, 1e5 quads, 2 threads).

So each thread (*worker*) first takes the items of its own share from the front, one at a time,
and once it is out of them takes the items of the other shares from their back, until every
share is exhausted. On a quiet machine the threads do their own shares, as a static schedule
does, and only the last few items move; a slowed thread's share is finished by the others.
(With Numba's TBB layer the iterations of ``prange(n_workers)`` are themselves handed to the
threads as they come; the shares still hold, only not one per thread for certain.)

A share's state is one int64 counter: the items taken from the front in its low 32 bits, those
taken from the back in its high 32 bits. Every draw adds one to either half with a single atomic
fetch-and-add and looks at the value before: the draw is valid if fewer than the share's size
had been taken in all. The draws on a share are ordered by the atomic, so the front and back
items handed out never meet. Which thread does an item changes nothing in its result (the items
write disjoint data): results stay bit-identical whatever the thread count or timing, and the
loop is correct however many of the workers actually run (a worker that never runs leaves its
share to the others).
"""

from __future__ import annotations

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["COUNTER_STRIDE", "fetch_add", "reset_shares", "take_item"]

#: Slots between two shares' counters: 64 bytes, one cache line each, so that a worker drawing
#: from its own share does not invalidate the line of another's.
COUNTER_STRIDE = 8
_FRONT = 1
_BACK = 1 << 32
_LOW = (1 << 32) - 1


@intrinsic
def fetch_add(typingctx, counter, index, value):
    """Atomically add ``value`` to ``counter[index]`` and return its previous value.

    Callable from compiled code only. ``counter`` is a 1-D int64 array. The ordering is
    *monotonic* (relaxed): the counters only hand out item numbers; the data the items write
    is published to the other threads by the barrier at the end of the parallel loop.
    """
    if not (isinstance(counter, types.Array) and counter.ndim == 1
            and counter.dtype == types.int64 and isinstance(index, types.Integer)
            and isinstance(value, types.Integer)):
        return None
    signature = types.int64(counter, types.intp, types.int64)

    def codegen(context, builder, sig, args):
        array_type = sig.args[0]
        array = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, array, [args[1]])
        return builder.atomic_rmw("add", pointer, args[2], "monotonic")

    return signature, codegen


@njit(cache=True, inline="always")
def reset_shares(counters, loop, n_workers):
    """Zero the share counters of loop ``loop`` (serially, before the parallel loop)."""
    for share in range(n_workers):
        counters[(loop * n_workers + share) * COUNTER_STRIDE] = 0


@njit(cache=True, inline="always")
def take_item(counters, loop, worker, visit, n_workers, n_items):
    """The next item for ``worker``: from its own share, else from the others' backs.

    Parameters
    ----------
    counters : (n_loops * n_workers * COUNTER_STRIDE,) int64
        The share counters of every loop, zeroed by :func:`reset_shares` before each loop.
    loop : int
        Which loop's counters to draw from.
    worker : int
        The calling worker (``0 <= worker < n_workers``): the iteration of ``prange(n_workers)``.
    visit : int
        The share to draw from first, as an offset from the worker's own: 0 at the start of
        the loop, then the ``visit`` this function returned last. The own share (0) is drawn
        from front to back, the share ``v > 0`` workers on from back to front; an exhausted
        share is left for the next.
    n_workers, n_items : int
        Workers of the loop, and items ``0 <= item < n_items`` to do; share ``s`` holds items
        ``s * n_items // n_workers`` to ``(s + 1) * n_items // n_workers - 1``.

    Returns
    -------
    item : int
        An item no other draw returns, or -1 once every share is exhausted.
    visit : int
        The share the item came from, to pass to the next call.
    """
    while visit < n_workers:
        share = (worker + visit) % n_workers
        first = share * n_items // n_workers
        size = (share + 1) * n_items // n_workers - first
        own = visit == 0
        before = fetch_add(counters, (loop * n_workers + share) * COUNTER_STRIDE,
                           _FRONT if own else _BACK)
        front = before & _LOW
        back = before >> 32
        if front + back < size:
            return (first + front if own else first + size - 1 - back), visit
        visit += 1
    return -1, visit
