#pragma once
// The limbs' share of motion compensation: after the whole body has been moved to each frame's
// reference time, what still moves (legs, arms) is estimated from the neighbouring frames.
//
// For a point q of frame k, m is the mean of frame k's points within `radius` of q. In a
// neighbouring frame j (moved by the whole-body motion body[k] - body[j] into frame k's
// place) the same part of the body is followed by a mean-shift: start at f = 0, take the mean
// m_j of frame j's points within `radius` of q + f, set f = m_j - m, repeat `iterations`
// times. Both balls are centred alike, so a part that did not move gives f = 0 exactly. f is
// how far that part moved relative to the body over t_ref[j] - t_ref[k]; the residual
// velocity is the least-squares slope of f over the time offsets of all neighbours used
// (sum f dt / sum dt^2). A point whose neighbourhood is empty in every neighbour gets 0.
//
// Time-aware matching (per-point times given): each ball's points were measured at known
// times, so a ball's mean stands for the part at the mean time of its points, not at the
// frame's reference time; dt is then the difference of those mean times (tbar_j - tbar_k).
// Where the scan pattern crosses a small region at one moment of the frame this removes a
// bias of up to half a frame in dt.
//
// Per cell (params.cell > 0): the frame's points are binned into cubic cells of that edge
// (floor(p / cell)); the match is made once per occupied cell, from the mean of the cell's
// points, and each point takes the point-count-weighted mean of the velocities of the
// occupied cells among the 3 x 3 x 3 around its own: a few times fewer queries, and the
// velocity smoothed along the body over about 1.5 cells.
#include <cstddef>
#include <vector>

#include "sprintblur/cloud.hpp"

namespace sprintblur {

struct ResidualFlowParams {
  double radius = 0.15;  // metres, finite, > 0
  int iterations = 1;    // mean-shift steps per neighbouring frame, 1..100
  int neighbours = 1;    // frames on each side used, 1..10
  double cell = 0.0;     // 0: a match per point; else the cell edge (metres, 1e-6..1e7)
};

// Throws std::invalid_argument for a radius, iteration or neighbour count out of range.
void validate_flow_params(const ResidualFlowParams& params);

// frames: F clouds, each already compensated to its own reference time t_ref[k] (strictly
// increasing, finite). body: F x 3 row-major whole-body position at each t_ref. times: empty
// (every ball stands at its frame's t_ref), or F pointers to frames[k].size finite per-point
// times (time-aware matching). velocity[k] receives frames[k].size x 3 values (metres per
// second). Deterministic and independent of `threads`; the clouds must outlive the call.
void residual_velocities(const std::vector<CloudView>& frames, const double* t_ref, const double* body,
                         const ResidualFlowParams& params, const std::vector<double*>& velocity, int threads = 1,
                         const std::vector<const double*>& times = {});

}  // namespace sprintblur
