"""The field world's per-element loops compiled (numba): the gimbal's sample and the pointing
patterns at the sub-step nodes.

Each is the numpy code it replaces element by element, with the same IEEE operations in the
same order (no fused multiply-add, no fast-math) and the same libm functions (numpy's float64
sin, cos, exp, arctan2 and numba's are glibc's here: ``test_batch_throughput.py`` holds them
equal on every element, with the numpy code as the reference, limits binding and non-finite
input). What the loops remove is the numpy way of doing it: tens of passes over the runs per
sub-step, each a call and a temporary, where one pass carries one element through in
registers (issue 17 item 5: the gimbal and the node patterns were ≈ 35 % of a field sweep).

numpy's ``minimum`` and ``maximum`` propagate NaN; :func:`_min` and :func:`_max` do the same
(the first operand when it is NaN, as numpy's scalar loops), so that a non-finite command
gives the same numbers here as there.

Imported when a world is built (numba's import and loading the cached machine code cost
≈ 0.7 s once per process); compiled once per machine into numba's cache beside this file.
"""

from __future__ import annotations

import math

from numba import njit

#: Pattern codes of :func:`node_patterns` (``optics.relative_pattern``'s names).
PATTERN_CODES = {'gaussian': 0, 'lambertian': 1, 'cosine_fov': 2}


@njit(cache=True, inline='always')
def _max(a: float, b: float) -> float:
    return a if (a >= b or a != a) else b


@njit(cache=True, inline='always')
def _min(a: float, b: float) -> float:
    return a if (a <= b or a != a) else b


@njit(cache=True, inline='always')
def servo_rate(error: float, rate_now: float, accel_max: float, rate_max: float, dt: float,
               margin: float) -> float:
    """Servo: the rate to end this sub-step with, so that the gimbal can still stop on the
    target braking at ``margin`` a_max (discrete braking curve), within the rate limit.

    In the frame where the error E = |e| is positive, with rate W now and W' at the end of
    the sub-step, the error left is E' = E − (W + W') dt / 2; W' solves W'² = 2 a' E'
    (braking from W' stops exactly on the target), at most 2E/dt − W (E' ≥ 0: no overshoot).
    """
    sign = 1.0 if error >= 0.0 else -1.0
    distance = sign * error
    rate = sign * rate_now
    brake = margin * accel_max
    rest = distance - 0.5 * rate * dt
    brake_dt = brake * dt
    braking = 0.5 * (-brake * dt + math.sqrt(brake_dt * brake_dt
                                             + 8.0 * brake * _max(rest, 0.0)))
    exact = 2.0 * distance / dt - rate
    target = _min(braking, exact) if rest >= 0.0 else exact
    return sign * _min(target, rate_max)


@njit(cache=True)
def advance_sample(angle, rate, commands, accel_max, rate_max, lower, upper, dt, position,
                   braking_margin, angles_out, accel_sum, cut):
    """Integrate one sample in place.

    Parameters
    ----------
    angle, rate : ndarray, shape (R, 2)
        The state at the start; left at the end of the sample.
    commands : ndarray, shape (Q, R, 2)
        The command in force in each sub-step.
    accel_max, rate_max, lower, upper : ndarray, shape (R, 2)
        The limits.
    dt : float
        Sub-step (s).
    position : bool
        Position mode (else acceleration mode).
    braking_margin : float
        The servo's fraction of a_max (``gimbal.BRAKING_MARGIN``).
    angles_out : ndarray, shape (R, Q, 2)
        Angles at the ends of the sub-steps (written).
    accel_sum : ndarray, shape (R, 2)
        Zeros in, the sum of the applied accelerations out.
    cut : ndarray, shape (R,)
        Zeros in, the sub-steps in which a limit cut the command (any axis) out.
    """
    runs = angle.shape[0]
    substeps = commands.shape[0]
    dt2 = dt * dt
    # sub-steps outside, runs inside: each sub-step's chain of dependent operations (a
    # division among them) overlaps with the other runs' instead of waiting for itself
    for q in range(substeps):
        for r in range(runs):
            off_any = False
            for a in range(2):
                theta = angle[r, a]
                omega = rate[r, a]
                amax = accel_max[r, a]
                rmax = rate_max[r, a]
                command = commands[q, r, a]
                if position:
                    error = command - theta
                    scaled = error / dt2
                    deadbeat = scaled - omega * 1.5 / dt
                    second = scaled - omega * 0.5 / dt
                    if abs(deadbeat) <= amax and abs(second) <= amax:
                        wanted = deadbeat
                    else:
                        wanted = (servo_rate(error, omega, amax, rmax, dt, braking_margin)
                                  - omega) / dt
                else:
                    wanted = command
                accel = _min(_max(wanted, -amax), amax)
                unlimited = accel * dt + omega
                over_rate = abs(unlimited) > rmax
                new_rate = _min(_max(unlimited, -rmax), rmax)
                new_angle = (omega + new_rate) * 0.5 * dt + theta
                limited = new_angle < lower[r, a] or new_angle > upper[r, a]
                if limited:
                    new_angle = _min(_max(new_angle, lower[r, a]), upper[r, a])
                    new_rate = 0.0
                applied = (new_rate - omega) / dt
                tolerance = (abs(wanted) + 1.0) * 1e-9
                if position:
                    off = abs(accel - wanted) > tolerance or limited or over_rate
                else:
                    off = abs(applied - wanted) > tolerance
                off_any = off_any or off
                accel_sum[r, a] += applied
                angles_out[r, q, a] = new_angle
                angle[r, a] = new_angle
                rate[r, a] = new_rate
            if off_any:
                cut[r] += 1.0


@njit(cache=True, inline='always')
def boresight(pan: float, tilt: float) -> tuple[float, float, float]:
    """``geometry.boresight_body`` of one [pan, tilt] (F1)."""
    cos_tilt = math.cos(tilt)
    return cos_tilt * math.cos(pan), cos_tilt * math.sin(pan), math.sin(tilt)


@njit(cache=True, inline='always')
def cross_norm_dot(u0: float, u1: float, u2: float, v0: float, v1: float,
                   v2: float) -> tuple[float, float]:
    """|u × v| (``geometry.cross_norm``) and u · v summed as numpy's einsum sums three
    products, (p0 + p2) + p1: ``geometry.angle_between`` is atan2 of the two."""
    cx = u1 * v2 - u2 * v1
    cy = u2 * v0 - u0 * v2
    cz = u0 * v1 - u1 * v0
    return math.sqrt(cx * cx + cy * cy + cz * cz), (u0 * v0 + u2 * v2) + u1 * v1


@njit(cache=True, inline='always')
def _pattern(psi: float, code: int, width_rad: float, order: float, fov_rad: float) -> float:
    """``optics.relative_pattern`` of one element."""
    if code == 0:
        ratio = psi / width_rad
        return math.exp(-ratio * ratio)
    if code == 1:
        if not psi < math.pi / 2:
            return 0.0
        base = abs(math.cos(psi))
        # numpy's array ** scalar takes these exponents by their own functions
        if order == 1.0:
            return base
        if order == 2.0:
            return base * base
        if order == 0.5:
            return math.sqrt(base)
        return base ** order
    return math.cos(psi) if psi <= fov_rad else 0.0


@njit(cache=True)
def node_patterns(angles, los, shared, led, receiver, psi_out, led_out, rx_out):
    """Pointing error ψ and the LED and receiver pattern gains at every node, in place.

    ψ = atan2(|b × l|, b · l) of the boresight b(pan, tilt) (geometry.boresight_body) and the
    LOS l (geometry.angle_between; the dot product summed as numpy's einsum sums three
    products, (p0 + p2) + p1). Where the LOS is the same at every node (``shared``: static
    robots), a node whose angles are bit for bit the previous node's copies its values
    (node_reuse: the same numbers).

    Parameters
    ----------
    angles : ndarray, shape (R, Q, 2)
        Gimbal angles at the nodes (rad).
    los : ndarray, shape (R, Q, 3)
        Unit LOS in the body frame (a broadcast view along Q when ``shared``).
    shared : bool
    led, receiver : tuple of (int, float, float, float)
        (pattern code, width (rad), Lambertian order, field of view (rad)).
    psi_out, led_out, rx_out : ndarray, shape (R, Q)
        Written.
    """
    runs, nodes = angles.shape[0], angles.shape[1]
    led_code, led_width, led_order, led_fov = led
    rx_code, rx_width, rx_order, rx_fov = receiver
    for r in range(runs):
        for q in range(nodes):
            pan, tilt = angles[r, q, 0], angles[r, q, 1]
            if shared and q > 0 and pan == angles[r, q - 1, 0] \
                    and tilt == angles[r, q - 1, 1] and _same_bits(pan, angles[r, q - 1, 0]) \
                    and _same_bits(tilt, angles[r, q - 1, 1]):
                psi_out[r, q] = psi_out[r, q - 1]
                led_out[r, q] = led_out[r, q - 1]
                rx_out[r, q] = rx_out[r, q - 1]
                continue
            b0, b1, b2 = boresight(pan, tilt)
            cross, dot = cross_norm_dot(b0, b1, b2, los[r, q, 0], los[r, q, 1], los[r, q, 2])
            psi = math.atan2(cross, dot)
            psi_out[r, q] = psi
            led_out[r, q] = _pattern(psi, led_code, led_width, led_order, led_fov)
            rx_out[r, q] = _pattern(psi, rx_code, rx_width, rx_order, rx_fov)


@njit(cache=True, inline='always')
def _same_bits(a: float, b: float) -> bool:
    """Equal values that are also equal bits (0.0 and -0.0 are not: their ψ may differ)."""
    return math.copysign(1.0, a) == math.copysign(1.0, b)


@njit(cache=True)
def binomial_exact_counts(uniform, probability, trials, exact_mean, uniform_min, uniform_max,
                          counts, big):
    """Binomial(n, p) counts by exact inversion of the CDF where n·min(p, 1 − p) ≤
    ``exact_mean`` (``photodiode.binomial_from_uniform``; ``big`` marks the others, whose
    counts the caller draws by the Cornish–Fisher quantile), in place.

    For p > 1/2 the count of 1 − p from 1 − u, flipped (n − k). The smallest k with
    CDF(k) ≥ u by the recursion pmf(k+1) = pmf(k) · ((n − k)/(k + 1) · p/(1 − p)), the CDF
    summed along k, up to k_max = min(n, ⌊μ + 12 √μ + 30⌋) of the largest mean μ of the
    inverted elements (beyond it the tail is < 1e-30).

    Parameters
    ----------
    uniform, probability : ndarray, shape (N,)
        u (clipped to [``uniform_min``, ``uniform_max``]) and p, already clipped to [0, 1].
    trials : int
    counts : ndarray of float, shape (N,)
        Written where not ``big``.
    big : ndarray of bool, shape (N,)
        Written.
    """
    size = uniform.shape[0]
    largest = 0.0
    found = False
    for i in range(size):
        p = probability[i]
        low = 1.0 - p if p > 0.5 else p
        mean = trials * low
        big[i] = not mean <= exact_mean
        if not big[i] and low > 0.0:
            largest = mean if not found else _max(largest, mean)
            found = True
    k_max = min(trials, int(largest + 12.0 * math.sqrt(largest) + 30.0)) if found else 0
    for i in range(size):
        if big[i]:
            continue
        p = probability[i]
        flip = p > 0.5
        low = 1.0 - p if flip else p
        count = 0.0
        if low > 0.0:
            u = _min(_max(1.0 - uniform[i] if flip else uniform[i], uniform_min), uniform_max)
            pmf = math.exp(trials * math.log1p(-low))
            odds = low / (1.0 - low)
            cdf = pmf
            k = 0
            while k < k_max and cdf < u:
                count += 1.0
                pmf = pmf * ((trials - k) / (k + 1.0) * odds)
                cdf = cdf + pmf
                k += 1
        counts[i] = trials - count if flip else count
