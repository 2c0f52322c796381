// PlannerParams: the online planner's configurable constants that are not DMP parameters
// (those live in DmpParams, the coupling gains c1, c2 included). Carried by the model file
// (payload.planner) so that a machine's behaviour is fixed by the one file it loads.
//
// JSON form (payload.planner of "xcv-model" v2):
//   {"modulation": true,        // force-feedback modulation (eq. 12-13) on by default
//    "retreat_factor": 2.0,     // retreat when F > retreat_factor * F_th(T)
//    "max_sensor_age": 0.05,    // [s] a sample this long after the previous one is stale
//    "max_bucket_rate": 0.7,    // [rad/s] limit of the commanded bucket angle, 0: none
//    "force_lead": 0.1,         // [s] the modulation acts on F + force_lead * rising dF/dt
//    "force_lead_filter": 0.05, // [s] time constant of that dF/dt's low-pass
//    "force_blend": 0.5,        // modulation direction: 0 the slope normal (eq. 13), 1 the
//                               // observed force's direction
//    "modulation_onset": 0.9,   // eq. (12) modulates above modulation_onset x F_th
//    "recovery_time": 0.5,      // [s] back to the nominal plan below recovery_band x F_th
//    "recovery_band": 0.6,
//    "min_cut_area": 1.45,      // [m^2] deepen a plan that cuts less; xcv-train: the experts'
//    "tracking_relief": 0.05}   // [s] while modulating, take out the target's lead on the tooth
// The last eight are optional (files written before them: force_lead 0, force_blend 0,
// modulation_onset 1, recovery_time 0, min_cut_area 0 and tracking_relief 0, the paper's
// planner; force_lead_filter 0.05 and recovery_band 0.6).
#pragma once

#include <string>

#include "xcv/json_io.h"
#include "xcv/status.h"

namespace xcv {

struct PlannerParams {
  /// Whether the planner modulates the DMP with the observed excavation force by default
  /// (eq. 12-13); off gives the nominal, open-loop plan.
  bool modulation = true;
  /// Force above retreat_factor * F_th(T) (the expert force threshold of the task) makes the
  /// planner retreat [-]; > 1.
  double retreat_factor = 2.0;
  /// Largest accepted time between consecutive sensor samples' time stamps (one stamp for the
  /// joint angles, rates and pressures) [s]; a later sample is stale and puts the planner in
  /// its fault state. Not an age: a frozen sensor whose samples carry fresh stamps passes. In
  /// (0, 1].
  double max_sensor_age = 0.05;
  /// Largest change of the commanded bucket angle [rad/s]; 0: unlimited. At the turn from drag
  /// to lift the Sec. III-C angle follows the path heading, which turns at up to 200 deg/s; the
  /// bucket cylinder cannot follow and the lagging bucket ploughs into the soil
  /// (docs/evaluation.md). In [0, kMaxBucketRate].
  double max_bucket_rate = 0.7;
  /// Largest max_bucket_rate [rad/s]: twice PlannerOptions::max_joint_rate, the rate above
  /// which a measured joint faults the planner; a larger limit is no limit.
  static constexpr double kMaxBucketRate = 10.0;
  /// Lead of the modulation's force [s] (xcv/force_lead.h): eq. (12) compares F_xcv + force_lead
  /// * max(0, dF_xcv/dt) with F_th, so the modulation acts while the force climbs; 0: the
  /// paper's F_xcv. The default is the calibration of docs/evaluation.md. In [0, 1].
  double force_lead = 0.1;
  /// Time constant of the low-pass on dF_xcv/dt [s]; in [0, 1].
  double force_lead_filter = 0.05;
  /// Direction of the modulation term: unit((1 - b) n + b f_hat) with n the slope's upward
  /// normal (eq. 13) and f_hat the observed force on the tooth's direction (the way the ground
  /// pushes the bucket); 0: the paper's normal. The default is the calibration of
  /// docs/evaluation.md. In [0, 1].
  double force_blend = 0.5;
  /// Where the modulation starts, as a fraction of F_th(T): eq. (12) takes w = F - onset x
  /// F_th. Eq. (11) is a proportional law: to hold the target up against the DMP's pull it
  /// needs some excess, so with onset 1 (the paper) the force regulates at 1.05-1.15 F_th;
  /// a lower onset regulates nearer the expert's level at the cost of some fill. The expert
  /// threshold itself (PlannerOutput::f_threshold, the retreat's reference) is unchanged. The
  /// default is the calibration of docs/evaluation.md. In [0.5, 1].
  double modulation_onset = 0.9;
  /// Time constant [s] with which the DMP returns to the nominal plan once the force is below
  /// recovery_band x F_th (xcv/dmp.h RecoveryTerm, through eq. 11's coupling): eq. (11)
  /// integrates C into the DMP's position, so a short force peak in the plunge left the rest of
  /// the drag shallower (slope28 round 2: 0.13 m above its plan for 2 s, half a bucket). Only
  /// for tasks within 2 deg / 0.1 m of the trained range (beyond, the plan is extrapolated).
  /// 0: off (the paper). 0 or in [0.05, 10].
  double recovery_time = 0.5;
  /// Fraction of F_th(T) below which the recovery acts; in [0, modulation_onset].
  double recovery_band = 0.6;
  /// Smallest cut [m^2] of the nominal plan (xcv/bucket_angle.h CutArea: the section between
  /// the scanned ground and the plan). A plan for the scan that cuts A < min_cut_area is
  /// deepened: every point below the scanned ground goes down by min(d, its depth below it),
  /// ramped in over the phase 0.2-0.35 so that the plunge stays as planned, with the offset d
  /// (at most 0.3 m) that makes the plan cut min_cut_area (the preview plan included):
  /// the network's plan for some task parameters cuts far less than the experts did (slope28's
  /// held-out cycle: 0.52 against the expert's 1.27 m^2). xcv-train sets it to the median of
  /// the experts' cuts (their tooth paths on their scans); 0: off (the paper). 0 or in
  /// [0.1, 10].
  double min_cut_area = 0.0;
  /// Time constant [s] with which, while eq. (12) modulates (F above modulation_onset x F_th),
  /// the DMP's lead on the measured tooth into the soil is taken out through eq. 11's coupling
  /// (xcv/dmp.h TrackingReliefTerm): the target's component beyond the tooth along the way the
  /// tooth pushes (against the observed force). A tooth held back by the soil lags its target
  /// by up to 0.2 m, its joint controllers keep building force toward it, and the modulation's
  /// lift first has to cancel that lead before the force falls (slope35: 0.96 -> 1.16 F_th
  /// while the target was still below the stalled tooth). The default is the calibration of
  /// docs/evaluation.md; 0: off (the paper). 0 or in [0.02, 1].
  double tracking_relief = 0.05;

  /// True if every value is finite and in range; otherwise `why` (optional) names the field
  /// ("retreat_factor: must be > 1").
  bool IsValid(std::string* why) const;
};

/// Reads the JSON form above; `path` names the object in messages ("payload.planner").
/// modulation, retreat_factor, max_sensor_age and max_bucket_rate are required, the others
/// optional; unknown fields are errors.
Status ParsePlannerParams(const Json& j, const std::string& path, PlannerParams* out);
Json PlannerParamsToJson(const PlannerParams& params);

}  // namespace xcv
