"""Contact colouring on the device, for the coloured Gauss-Seidel sweep (`gauss_seidel`).

Two contacts conflict when they share a body (walls are not bodies). A colouring gives no
two conflicting contacts one colour, so all contacts of one colour can be solved at once
and write their bodies' velocities without atomics. It is rebuilt every step from the
step's body -> contact lists, in rounds until every contact has a colour:

1. `propose`: every uncoloured contact c counts its uncoloured neighbours that rank
   above it (k) and proposes the (k+1)-th smallest colour that no coloured neighbour
   holds: the contacts of one body, which all conflict, propose different colours at once
   (plain Jones-Plassmann would colour one of them per round);
2. `resolve`: c keeps its proposal unless an uncoloured neighbour that ranks above it
   proposed the same colour (the top-ranked uncoloured contact always keeps its own);
3. `apply`: the kept proposals become colours.

Ranks are a hash of the contact index, so the colouring, like the contact list, is the
same on every run; every launch reads only what the launch before it wrote, which keeps
the result independent of thread order. Then the colours are counted, scanned into
`color_start` and each contact's index written into `color_order` at its colour's run
(`order_by_color`; the order inside a run is free: its contacts are independent).

`color_state` (4,) int = [number of colours, a contact waits (this round), contacts past
MAX_COLORS, the sweep's colour cursor]; `color_cond` (1,) is the loop flag of the rounds
(1 while some contact is uncoloured); `color_proposal` (C,) holds the round's proposals
(-1: coloured already) and `color_keep` (C,) what `resolve` decided.
"""

import warp as wp

from .enums import Stat

MAX_COLORS = wp.constant(256)  # contacts whose colour would reach it are counted in color_state[2]


@wp.func
def priority(c: int):
    """An integer hash of the contact index (a multiply-xorshift mix): neighbours' ranks
    look random, which keeps the number of rounds near log(contacts)."""
    x = wp.uint32(c)
    x = ((x >> wp.uint32(16)) ^ x) * wp.uint32(0x45D9F3B)
    x = ((x >> wp.uint32(16)) ^ x) * wp.uint32(0x45D9F3B)
    return (x >> wp.uint32(16)) ^ x


@wp.func
def beats(d: int, c: int):
    """Whether contact d ranks above c (hash, then index)."""
    pd = priority(d)
    pc = priority(c)
    return pd > pc or (pd == pc and d > c)


@wp.kernel
def begin_coloring(
    count: wp.array(dtype=int),
    # Out:
    color: wp.array(dtype=int),
    color_count: wp.array(dtype=int),
    color_fill: wp.array(dtype=int),
    color_state: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
):
    c = wp.tid()
    if c < MAX_COLORS:
        color_count[c] = 0
        color_fill[c] = 0
    if c == 0:
        color_state[0] = 0
        color_state[1] = 0
        color_state[2] = 0
        color_state[3] = 0
        color_cond[0] = 1
    if c < count[0]:
        color[c] = -1


@wp.func
def side_entries(side: int, ba: int, bb: int, body_start: wp.array(dtype=int), body_count: wp.array(dtype=int)):
    """The body-list range of a contact's side (0: body ba, 1: body bb); empty for a wall."""
    b = ba
    if side == 1:
        b = bb
    lo = int(0)
    hi = int(0)
    if b >= 0:
        lo = body_start[b]
        hi = lo + body_count[b]
    return lo, hi


@wp.func
def free_color(
    c: int,
    ba: int,
    bb: int,
    skip: int,
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color: wp.array(dtype=int),
):
    """The (skip + 1)-th smallest colour that no coloured contact of body ba or bb (other
    than c) holds, found 31 colours at a time with a bit mask."""
    base = int(0)
    left = skip
    while True:
        m = int(0)
        for side in range(2):
            lo, hi = side_entries(side, ba, bb, body_start, body_count)
            for k in range(lo, hi):
                d = body_list[k] >> 1
                if d != c:
                    j = color[d] - base
                    if j >= 0 and j < 31:
                        m = m | (1 << j)
        for j in range(31):
            if (m & (1 << j)) == 0:
                if left == 0:
                    return base + j
                left = left - 1
        base = base + 31
    return -1


@wp.kernel
def propose(
    count: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color: wp.array(dtype=int),
    # Out:
    color_proposal: wp.array(dtype=int),
):
    c = wp.tid()
    if color_cond[0] == 0 or c >= count[0]:
        return
    if color[c] >= 0:
        color_proposal[c] = -1
        return
    ba = c_body_a[c]
    bb = c_body_b[c]
    above = int(0)  # uncoloured neighbours that rank above c
    for side in range(2):
        lo, hi = side_entries(side, ba, bb, body_start, body_count)
        for k in range(lo, hi):
            d = body_list[k] >> 1
            if d != c and color[d] < 0 and beats(d, c):
                above = above + 1
    color_proposal[c] = free_color(c, ba, bb, above, body_start, body_count, body_list, color)


@wp.kernel
def resolve(
    count: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color_proposal: wp.array(dtype=int),
    # Out:
    color_keep: wp.array(dtype=int),
):
    c = wp.tid()
    if color_cond[0] == 0 or c >= count[0]:
        return
    mine = color_proposal[c]
    keep = int(0)
    if mine >= 0:
        keep = int(1)
        for side in range(2):
            lo, hi = side_entries(side, c_body_a[c], c_body_b[c], body_start, body_count)
            for k in range(lo, hi):
                d = body_list[k] >> 1
                if d != c and color_proposal[d] == mine and beats(d, c):
                    keep = int(0)
    color_keep[c] = keep


@wp.kernel
def apply(
    count: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
    color_proposal: wp.array(dtype=int),
    color_keep: wp.array(dtype=int),
    # In/out:
    color: wp.array(dtype=int),
    color_count: wp.array(dtype=int),
    color_state: wp.array(dtype=int),
):
    """Kept proposals become colours (a colour past MAX_COLORS is counted in
    color_state[2] and clamped); a contact still uncoloured raises the waiting flag."""
    c = wp.tid()
    if color_cond[0] == 0 or c >= count[0]:
        return
    if color[c] >= 0:
        return
    if color_keep[c] == 0:
        color_state[1] = 1
        return
    k = color_proposal[c]
    if k >= MAX_COLORS:
        wp.atomic_add(color_state, 2, 1)
        k = MAX_COLORS - 1  # counted: the sweep of such a step is not a Gauss-Seidel sweep
    color[c] = k
    wp.atomic_add(color_count, k, 1)
    wp.atomic_max(color_state, 0, k + 1)


@wp.kernel
def end_round(color_state: wp.array(dtype=int), color_cond: wp.array(dtype=int)):
    """The loop flag of the rounds: 1 while a contact waits (color_state[1], raised by
    `apply`), which is then cleared for the next round."""
    color_cond[0] = color_state[1]
    color_state[1] = 0


@wp.kernel
def order_by_color(
    count: wp.array(dtype=int),
    color: wp.array(dtype=int),
    color_start: wp.array(dtype=int),
    # Out:
    color_fill: wp.array(dtype=int),
    color_order: wp.array(dtype=int),
):
    c = wp.tid()
    if c >= count[0]:
        return
    k = color[c]
    color_order[color_start[k] + wp.atomic_add(color_fill, k, 1)] = c


@wp.kernel
def coloring_stats(
    step_counter: wp.array(dtype=int),
    hist_len: int,
    color_state: wp.array(dtype=int),
    # Out:
    stats_int: wp.array3d(dtype=int),
):
    slot = step_counter[0] % hist_len  # (method="gauss_seidel" runs one scene)
    stats_int[slot, 0, Stat.COLORS] = color_state[0]
    stats_int[slot, 0, Stat.COLOR_OVERFLOW] = color_state[2]
