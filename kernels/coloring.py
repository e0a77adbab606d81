"""Contact colouring on the device, for the coloured Gauss-Seidel sweep (`gauss_seidel`).

Two contacts conflict when they share a body (walls are not bodies). A colouring gives no
two conflicting contacts one colour, so all contacts of one colour can be solved at once
and write their bodies' velocities without atomics. It is rebuilt every step from the
step's body -> contact lists, in rounds of Jones-Plassmann: each round, every uncoloured
contact whose priority beats that of every uncoloured neighbour is selected
(`select_round`), and the selected ones (never neighbours of each other) take the
smallest colour no neighbour holds (`assign_round`). Priorities are a hash of the
contact index, so the colouring, like the contact list, is the same on every run.
Selecting and assigning are two launches: no contact reads a colour written in the same
launch, which keeps the result independent of thread order.

Then the colours are counted, scanned into `color_start` and each contact's index is
written into `color_order` at its colour's run (`order_by_color`); the order inside a
run is free (its contacts are independent). `color_state` (4,) int = [number of colours,
a contact waits (this round), contacts past MAX_COLORS, the sweep's colour cursor];
`color_cond` (1,) is the loop flag of the rounds (1 while some contact is uncoloured).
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
def blocked_by(
    c: int,
    b: int,
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color: wp.array(dtype=int),
):
    """Whether an uncoloured contact of body b other than c ranks above c."""
    s = body_start[b]
    for k in range(s, s + body_count[b]):
        d = body_list[k] >> 1
        if d != c and color[d] < 0 and beats(d, c):
            return True
    return False


@wp.kernel
def select_round(
    count: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color: wp.array(dtype=int),
    # Out: 1 for the contacts that take a colour this round
    selected: wp.array(dtype=int),
):
    c = wp.tid()
    if color_cond[0] == 0 or c >= count[0]:
        return
    sel = 0
    if color[c] < 0:
        sel = 1
        if blocked_by(c, c_body_a[c], body_start, body_count, body_list, color):
            sel = 0
        bb = c_body_b[c]
        if sel == 1 and bb >= 0:
            if blocked_by(c, bb, body_start, body_count, body_list, color):
                sel = 0
    selected[c] = sel


@wp.func
def used_colors(
    c: int,
    b: int,
    base: int,
    mask: int,
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    color: wp.array(dtype=int),
):
    """mask with bit j set for every colour base + j (0 <= j < 31) that a contact of body
    b other than c holds."""
    m = mask
    s = body_start[b]
    for k in range(s, s + body_count[b]):
        d = body_list[k] >> 1
        if d != c:
            j = color[d] - base
            if j >= 0 and j < 31:
                m = m | (1 << j)
    return m


@wp.kernel
def assign_round(
    count: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    selected: wp.array(dtype=int),
    # In/out:
    color: wp.array(dtype=int),
    color_count: wp.array(dtype=int),
    color_state: wp.array(dtype=int),
    color_cond: wp.array(dtype=int),
):
    """Each selected contact takes the smallest colour its neighbours do not hold (its
    neighbours are unselected, so no colour it reads changes in this launch). The loop
    flag is cleared by the first thread of the round and set again by any contact still
    uncoloured: the flag is read by the next round's launches only."""
    c = wp.tid()
    if color_cond[0] == 0 or c >= count[0]:
        return
    if selected[c] == 0:
        if color[c] < 0:
            color_state[1] = 1  # some contact waits for a later round
        return
    ba = c_body_a[c]
    bb = c_body_b[c]
    base = int(0)
    k = int(-1)
    while k < 0:
        m = used_colors(c, ba, base, 0, body_start, body_count, body_list, color)
        if bb >= 0:
            m = used_colors(c, bb, base, m, body_start, body_count, body_list, color)
        for j in range(31):
            if k < 0 and (m & (1 << j)) == 0:
                k = base + j
        base = base + 31
    if k >= MAX_COLORS:
        wp.atomic_add(color_state, 2, 1)
        k = MAX_COLORS - 1  # counted: the sweep of such a step is not a Gauss-Seidel sweep
    color[c] = k
    wp.atomic_add(color_count, k, 1)
    wp.atomic_max(color_state, 0, k + 1)


@wp.kernel
def end_round(color_state: wp.array(dtype=int), color_cond: wp.array(dtype=int)):
    """The loop flag of the rounds: 1 while a contact waits (color_state[1], raised by
    `assign_round`), which is then cleared for the next round."""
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
    stats_int: wp.array2d(dtype=int),
):
    slot = step_counter[0] % hist_len
    stats_int[slot, Stat.COLORS] = color_state[0]
    stats_int[slot, Stat.COLOR_OVERFLOW] = color_state[2]
