"""Body -> contact list for the deterministic per-body gather.

Each contact c puts the entry 2c (side a) into body_a's list and 2c + 1 (side b) into
body_b's list. Counts are integer atomics (order-free, so deterministic), starts come from
an exclusive scan, the fill uses atomics (order depends on scheduling), and each body's
segment is then sorted by entry so that the gather adds impulses in a fixed order:
bit-identical results run after run. `entry_slots` then records where each contact's
sides sit in the lists, so that the sweep can write each side's share of the impulse
straight into its entry (`jacobi.store_entries`) and the gather reads each body's entries
as one contiguous run.
"""

import warp as wp


@wp.kernel
def count_body_contacts(
    count: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    # Out:
    body_count: wp.array(dtype=int),
):
    c = wp.tid()
    if c >= count[0]:
        return
    wp.atomic_add(body_count, c_body_a[c], 1)
    bb = c_body_b[c]
    if bb >= 0:
        wp.atomic_add(body_count, bb, 1)


@wp.kernel
def fill_body_contacts(
    count: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    # Out:
    body_fill: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
):
    c = wp.tid()
    if c >= count[0]:
        return
    ba = c_body_a[c]
    k = wp.atomic_add(body_fill, ba, 1)
    body_list[body_start[ba] + k] = 2 * c
    bb = c_body_b[c]
    if bb >= 0:
        k = wp.atomic_add(body_fill, bb, 1)
        body_list[body_start[bb] + k] = 2 * c + 1


@wp.kernel
def sort_body_contacts(
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    # In/out:
    body_list: wp.array(dtype=int),
):
    """Insertion sort of each body's (short) segment."""
    b = wp.tid()
    s = body_start[b]
    n = body_count[b]
    for i in range(1, n):
        key = body_list[s + i]
        j = i - 1
        while j >= 0:
            if body_list[s + j] <= key:
                break
            body_list[s + j + 1] = body_list[s + j]
            j -= 1
        body_list[s + j + 1] = key


@wp.kernel
def entry_slots(
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    # Out:
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
):
    """Where each contact's two sides sit in the (sorted) body lists: the sweep writes
    its impulse into those entries and the gather sums each body's run of entries."""
    b = wp.tid()
    s = body_start[b]
    for k in range(s, s + body_count[b]):
        e = body_list[k]
        if e % 2 == 0:
            c_slot_a[e / 2] = k
        else:
            c_slot_b[e / 2] = k
