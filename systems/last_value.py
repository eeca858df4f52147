"""`LastValue`: a cache entry's recent results, reused when Drake recomputes it
at unchanged inputs.

Drake invalidates every state-dependent cache entry whenever the state may have
changed, not only when it did: in a Simulator step the per-step unrestricted
update (which usually does nothing) and the integrator mark the state changed
between the witness functions' evaluation at the end of a step and the next
step's first derivative, at the same state; a witness isolation or a rejected
step restarts from a state already evaluated. In the event-driven robust closed
loop (case 1) a quarter of the solutions and plant models were such repeats
(4,591 computed, 3,435 distinct). A `LastValue` keyed on the exact bytes of
everything the computation reads returns the earlier result instead; the
computation being a deterministic function of those bytes, the result is the
same, bit for bit.
"""

__all__ = ["LastValue", "ArraysKey"]


class LastValue:
    """The results of the last `size` keys computed by `Get` (first in, first
    out), returned again for an equal key (compared exactly, as bytes)."""

    def __init__(self, size: int = 1):
        self._size = size
        self._values = {}

    def Get(self, key: bytes, compute):
        """compute() if `key` is not among the last keys, else its result."""
        values = self._values
        if key in values:
            return values[key]
        if len(values) >= self._size:
            del values[next(iter(values))]  # the oldest
        value = values[key] = compute()
        return value


def ArraysKey(*arrays) -> bytes:
    """The exact bytes of `arrays` (numpy arrays), as one key (for a call site
    whose arrays have fixed dtypes and shapes, so that equal keys mean equal
    arrays)."""
    return b"".join([a.tobytes() for a in arrays])  # tobytes is in C order
