"""What the G-code kernel writes: record and note tables, codes, and their buffers.

The kernel (:mod:`.modal`) fills growing record buffers, one row per motion record, and
an int64 ``notes`` table whose rows hold byte spans into the input for everything Python
looks at later (events, feature tags, warnings). Errors stop the pass and come back as
codes; :mod:`.messages` turns notes and codes into text.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from numba import types as nt

# --- record layout ------------------------------------------------------------------
# P (cap, 3): x y z; S (3, cap): rows e, feed (mm/s), dwell (s); L (cap,): line;
# K (2, cap) uint8: rows kind, flags. Rows of S and K are the output columns as they are.
MOTION, E_ONLY, DWELL = 0, 1, 2
FLAG_VERTEX, FLAG_ARC, FLAG_G0 = 1, 2, 4

# --- notes: (type, line, record count, span start, span end, arg) ---------------------
N_EVENT = 0        # span = command text (no N word, checksum, comment)
N_TAG = 1          # ;TYPE:... / ; feature ... line; span = tag text, arg = hash
N_TRAIL = 2        # trailing comment on G0-G3; span = comment text, arg = hash
W_UNKNOWN_G = 3    # unknown G code; span = the G word, arg = code * 1e6 + subcode + 1
W_POSITION = 4     # axis position unknown at first motion, home assumed; arg = axis
W_CHECKSUM = 5     # arg = computed * 1000 + given
W_WORD = 6         # word not used by the command, ignored; span = word, arg = G number
W_FEED = 7         # F <= 0 ignored; span = word
W_BAD_CHECKSUM = 8  # '*' not followed by a number; span = from '*'

# --- error codes (err = code, line, byte pos, aux; errf = floats) ---------------------
E_NUMBER = 1       # malformed number, pos = word start
E_CHAR = 2         # unexpected character, pos
E_PLANE = 3        # G18 / G19, aux = 18 or 19
E_UNKNOWN_POS = 4  # relative move / arc on an axis whose position is unknown, aux = axis
E_R_SMALL = 5      # R-form radius too small, errf = r, half chord
E_IJ_RADIUS = 6    # I/J centre not equidistant, errf = r start, r end
E_ARC_NO_CENTRE = 7
E_ARC_BOTH = 8
E_ARC_R_FULL = 9
E_MULTI_CMD = 10   # pos = second command word
E_DWELL_NEG = 11
E_ARC_ZERO_R = 12
E_ARC_TOO_LONG = 13  # errf = number of segments
E_REPEAT = 14      # a word given twice on one line, pos = the second
E_RANGE = 15       # a number beyond MAX_WORD_VALUE, pos = word start
W_BARE = 9         # a bare G or M without a number, kept as an event; span = the letter

MAX_ARC_SEGMENTS = 1_000_000   # one arc longer than this many segments is an error
MAX_WORD_VALUE = 1e9           # |value| of a word (1000 km in mm): more is a broken file

# The helpers are compiled into the kernel that calls them, so a run loads that kernel alone.
# Those called with literal codes or mixed types (note, reserve, put; lexer's is_ws and
# is_letter) have explicit signatures instead: one compile each, not one per literal, at the
# price of a load of their own at import
I64, F64, BOOL = nt.int64, nt.float64, nt.boolean
I1 = nt.Array(nt.int64, 1, "C")
F2 = nt.Array(nt.float64, 2, "C")
I2 = nt.Array(nt.int64, 2, "C")
U2 = nt.Array(nt.uint8, 2, "C")


@njit(I2(I2, I64, I64, I64, I64, I64, I64, I64), cache=True)
def note(notes, nn, t, line, rec, s, e, arg):
    if nn >= notes.shape[0]:
        new = np.empty((notes.shape[0] * 2, 6), np.int64)
        for q in range(nn):
            for c in range(6):
                new[q, c] = notes[q, c]
        notes = new
    notes[nn, 0] = t
    notes[nn, 1] = line
    notes[nn, 2] = rec
    notes[nn, 3] = s
    notes[nn, 4] = e
    notes[nn, 5] = arg
    return notes


@njit(nt.Tuple((F2, F2, I1, U2))(F2, F2, I1, U2, I64, I64), cache=True)
def reserve(P, S, L, K, nrec, extra):
    """Room for ``extra`` more records (capacity doubles; untouched pages cost nothing)."""
    need = nrec + extra
    if need <= L.shape[0]:
        return P, S, L, K
    cap = max(need, 2 * L.shape[0])
    P2 = np.empty((cap, 3))
    S2 = np.empty((3, cap))
    L2 = np.empty(cap, np.int64)
    K2 = np.empty((2, cap), np.uint8)
    for q in range(nrec):
        P2[q, 0] = P[q, 0]
        P2[q, 1] = P[q, 1]
        P2[q, 2] = P[q, 2]
        L2[q] = L[q]
    for r in range(3):
        for q in range(nrec):
            S2[r, q] = S[r, q]
    for r in range(2):
        for q in range(nrec):
            K2[r, q] = K[r, q]
    return P2, S2, L2, K2


@njit(nt.none(F2, F2, I1, U2, I64, F64, F64, F64, F64, F64, F64, I64, I64, I64), cache=True)
def put(P, S, L, K, k, x, y, z, e, f, d, line, kind, flags):
    P[k, 0] = x
    P[k, 1] = y
    P[k, 2] = z
    S[0, k] = e
    S[1, k] = f
    S[2, k] = d
    L[k] = line
    K[0, k] = kind
    K[1, k] = flags
