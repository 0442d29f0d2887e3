// The per-grain records of the DEM kernel: what a pair pass reads of each of its two grains,
// stored grain after grain in two arrays of records instead of one array per field.
//
// Why records: a pair reads 12 numbers of two grains. With one array per field the pair loop
// streams 3 fronts (the partners in the same row, the next row and the next layer of the
// packing) through 12 arrays each, more streams than the hardware prefetcher follows, and at
// 10^6 grains the pair pass took twice its in-cache time. Two records split by use keep the
// strain pass (position and radius only) from dragging the velocities through the cache:
//   position record (4 doubles, 32 B): x, y, z (m), radius (m) - every pass;
//   motion record (8 doubles, 64 B): velocity (m/s), 1/mass (1/kg, mass scaled), angular
//   velocity (rad/s), 1/moment of inertia - the pair forces and the integration.
// theta (written by pass 1, read by pass 2) stays an array of its own, so that pass 1 does
// not rewrite whole records.
#pragma once

#include <cstddef>

namespace mpdem::validate::dem::detail {

enum PositionField : int { kX, kY, kZ, kRadius, kPositionFields };
enum MotionField : int { kVx, kVy, kVz, kInvMass, kWx, kWy, kWz, kInvInertia, kMotionFields };
// The kernels index grain i's fields as position[4 i + field] and motion[8 i + field].
static_assert(kPositionFields == 4 && kMotionFields == 8, "record sizes");

}  // namespace mpdem::validate::dem::detail
