// The 100 Hz path's calls are noexcept (the firmware contract, README "Firmware"): if one lost
// its noexcept this file stops compiling. Compiled into planner_test.
#include <array>

#include "xcv/angle_rates.h"
#include "xcv/bucket_angle.h"
#include "xcv/dig_task.h"
#include "xcv/dmp.h"
#include "xcv/dynamics.h"
#include "xcv/force_lead.h"
#include "xcv/kinematics.h"
#include "xcv/mlp.h"
#include "xcv/momentum_observer.h"
#include "xcv/planner.h"
#include "xcv/trajectory_model.h"

namespace xcv {
namespace {

template <typename T>
T& Ref() noexcept;  // std::declval, shorter
template <typename T>
const T& CRef() noexcept;
// The functions' own parameter type: Eigen::Ref's converting constructor is not noexcept (for
// another layout it copies), so passing a TerrainPoints would test the conversion instead.
using ScanRef = Eigen::Ref<const TerrainPoints>;

// Planner
static_assert(noexcept(Ref<Planner>().Step(CRef<PlannerInput>())));
static_assert(noexcept(Ref<Planner>().Begin(CRef<ScanRef>(), CRef<PlannerInput>())));
static_assert(noexcept(Ref<Planner>().Reset()));
// Observer, weigher, filters
static_assert(noexcept(Ref<MomentumObserver>().Update(0.0, CRef<Vec3>(), CRef<Vec3>(),
                                                      CRef<std::array<double, 6>>())));
static_assert(noexcept(Ref<MomentumObserver>().UpdateWithTorque(0.0, CRef<Vec3>(), CRef<Vec3>(),
                                                                CRef<Vec3>())));
static_assert(noexcept(Ref<MomentumObserver>().Reset(0.0, CRef<Vec3>(), CRef<Vec3>(),
                                                     CRef<std::array<double, 6>>())));
static_assert(noexcept(Ref<PayloadWeigher>().Add(CRef<ObserverOutput>(), CRef<Vec3>(),
                                                 CRef<Vec3>())));
static_assert(noexcept(Ref<AngleRateFilter>().Update(0.0, CRef<Vec3>())));
static_assert(noexcept(Ref<ForceLead>().Update(0.0)));
// Plan: DMP, network, rollout, task extraction
static_assert(noexcept(Ref<Dmp2>().Step(CRef<Vec2>(), CRef<Vec2>())));
static_assert(noexcept(CRef<Mlp>().Forward(CRef<Vec3>())));
static_assert(noexcept(CRef<TrajectoryModel>().Rollout(CRef<TaskParams>(), CRef<Vec2>(),
                                                       static_cast<NominalPlan*>(nullptr))));
static_assert(noexcept(Ref<DigTaskExtractor>().Extract(CRef<ScanRef>(),
                                                       static_cast<DigTask*>(nullptr))));
// Bucket angle and kinematics
static_assert(noexcept(BucketAngle(CRef<Vec2>(), CRef<Vec2>(), 0.0, CRef<TerrainProfile>(),
                                   CRef<CollisionTriangle>(), CRef<BucketAngleOptions>())));
static_assert(noexcept(Ref<TerrainProfile>().Carve(CRef<Vec2>(), CRef<Vec2>())));
static_assert(noexcept(CRef<Kinematics>().Forward(CRef<Vec3>())));
static_assert(noexcept(CRef<Kinematics>().Inverse(CRef<Vec3>(), static_cast<Vec3*>(nullptr))));
static_assert(noexcept(CRef<Kinematics>().Jacobian(CRef<Vec3>())));
static_assert(noexcept(CRef<Kinematics>().CylinderLengths(CRef<Vec3>())));
static_assert(noexcept(TaskWrenchFromJointTorque(CRef<Kinematics>(), CRef<Vec3>(), CRef<Vec3>(),
                                                 static_cast<Vec3*>(nullptr))));
static_assert(
    noexcept(NearestReachablePhi(CRef<Kinematics>(), CRef<Vec2>(), 0.0, CRef<ReachablePhiSearch>(),
                                 static_cast<double*>(nullptr), static_cast<Vec3*>(nullptr))));
static_assert(noexcept(ArmRelativePhi(CRef<Kinematics>(), CRef<Vec2>(), 0.0, 0.0,
                                      static_cast<double*>(nullptr))));
static_assert(noexcept(CRef<BucketSchedule>().Predict(0.0, CRef<TaskParams>())));
// The coupling terms of Step, and the dynamics the observer evaluates
static_assert(noexcept(ModulationDirection(CRef<Vec2>(), CRef<Vec2>(), 0.0)));
static_assert(noexcept(ModulationTerm(0.0, 0.0, CRef<Mat2>(), CRef<Vec2>())));
static_assert(noexcept(RecoveryTerm(CRef<Vec2>(), CRef<Mat2>(), CRef<DmpParams>(), 0.0)));
static_assert(noexcept(TrackingReliefTerm(CRef<Vec2>(), CRef<Vec2>(), CRef<Vec2>(), CRef<Mat2>(),
                                          CRef<DmpParams>(), 0.0)));
static_assert(noexcept(CRef<Dynamics>().MassMatrix(CRef<Vec3>())));
static_assert(noexcept(CRef<Dynamics>().Coriolis(CRef<Vec3>(), CRef<Vec3>())));
static_assert(noexcept(CRef<Dynamics>().Gravity(CRef<Vec3>())));

}  // namespace
}  // namespace xcv
