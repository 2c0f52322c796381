// Tests of the machine config loader: the shipped file, the JSON round trip, provenance of every
// value, and that each kind of bad input is rejected with a message naming the field.
#include "xcv/machine_config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "xcv/json_io.h"
#include "xcv/types.h"

#include "support/alloc_guard.h"

namespace xcv {
namespace {

const char kShipped[] = XCV_SOURCE_DIR "/data/machine_dx380lc.json";

Json ShippedJson() {
  std::string text;
  const Status s = ReadTextFile(kShipped, &text);
  EXPECT_TRUE(s.ok()) << s.ToString();
  Json j;
  const Status p = ParseJson(text, kShipped, &j);
  EXPECT_TRUE(p.ok()) << p.ToString();
  return j;
}

TEST(MachineConfig, ShippedFileLoads) {
  MachineConfig c;
  const Status s = LoadMachineConfig(kShipped, &c);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_FALSE(c.name.empty());
  EXPECT_EQ(c.boom_length, 6.45);
  EXPECT_EQ(c.arm_length, 3.2);
  EXPECT_EQ(c.bucket.length, 1.85);
  EXPECT_EQ(c.boom_cylinder.count, 2);
  EXPECT_EQ(c.arm_cylinder.count, 1);
  EXPECT_EQ(c.bucket_cylinder.count, 1);
  EXPECT_EQ(c.bucket.tooth, Vec2(c.bucket.length, 0.0));
  EXPECT_NEAR(c.bucket.rated_capacity, 1.9, 0.2);
  EXPECT_NEAR(c.bucket.rated_payload, 3400.0, 300.0);
  EXPECT_NEAR(c.hydraulics.main_relief_pressure, 34.3e6, 1e5);
  // A 38 t machine: boom 3.5-4 t, arm 1.5-2 t, bucket with linkage 1.5-2 t.
  EXPECT_GE(c.mass_priors.boom.mass, 3500.0);
  EXPECT_LE(c.mass_priors.boom.mass, 4000.0);
  EXPECT_GE(c.mass_priors.arm.mass, 1500.0);
  EXPECT_LE(c.mass_priors.arm.mass, 2000.0);
  EXPECT_GE(c.mass_priors.bucket.mass, 1500.0);
  EXPECT_LE(c.mass_priors.bucket.mass, 2000.0);
  // Retracted/extended ratios of 1.5-1.7 (realistic cylinders).
  for (const CylinderSpec* cyl : {&c.boom_cylinder, &c.arm_cylinder, &c.bucket_cylinder}) {
    const double ratio = cyl->max_length / cyl->min_length;
    EXPECT_GE(ratio, 1.5);
    EXPECT_LE(ratio, 1.7);
  }
  // Relative ranges (deg): boom about -45..+60, arm about -160..-35, bucket ~170 of travel.
  const JointLimits& l = c.joint_limits;
  EXPECT_NEAR(l.arm.min * 180 / kPi, -160.0, 10.0);
  EXPECT_NEAR(l.arm.max * 180 / kPi, -35.0, 10.0);
  EXPECT_NEAR((l.bucket.max - l.bucket.min) * 180 / kPi, 170.0, 10.0);
  EXPECT_NEAR((l.boom.max - l.boom.min) * 180 / kPi, 105.0, 15.0);
}

TEST(MachineConfig, CylinderAreas) {
  CylinderSpec c;
  c.count = 2;
  c.bore = 0.15;
  c.rod = 0.105;
  // Computed independently: one 150 mm piston is 0.0176715 m^2, one 105 mm rod 0.0086590 m^2.
  EXPECT_NEAR(c.HeadArea(), 2 * 0.01767146, 1e-7);
  EXPECT_NEAR(c.RodArea(), 2 * (0.01767146 - 0.00865901), 1e-7);
}

TEST(MachineConfig, JsonRoundTripIsExact) {
  MachineConfig c;
  ASSERT_TRUE(LoadMachineConfig(kShipped, &c).ok());
  // In memory.
  MachineConfig c2;
  Status s = ParseMachineConfig(MachineConfigToJson(c), "<memory>", &c2);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c2 == c);
  EXPECT_EQ(MachineConfigToJson(c2), MachineConfigToJson(c));
  // Through text, with values that have no short decimal form.
  c.boom_length = 6.45 + 1.0 / 3.0 * 1e-9;
  c.mass_priors.arm.com = Vec2(1.0 / 3.0, std::nextafter(0.12, 1.0));
  Json j;
  ASSERT_TRUE(ParseJson(DumpJson(MachineConfigToJson(c), 2), "<text>", &j).ok());
  MachineConfig c3;
  s = ParseMachineConfig(j, "<text>", &c3);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c3 == c);
  EXPECT_EQ(c3.mass_priors.arm.com.y(), std::nextafter(0.12, 1.0));
  EXPECT_FALSE(c3 == c2);
  // The sources survive.
  EXPECT_EQ(c3.sources, c.sources);
  EXPECT_FALSE(c3.sources.empty());
}

// Numbers and arrays of numbers of `j` by dotted path, skipping "sources".
void NumericLeaves(const Json& j, const std::string& path, std::vector<std::string>* out) {
  if (j.is_number()) {
    out->push_back(path);
  } else if (j.is_array()) {
    bool numbers = !j.empty();
    for (const Json& e : j) numbers = numbers && e.is_number();
    ASSERT_TRUE(numbers) << path << ": arrays in the machine config hold numbers";
    out->push_back(path);
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (path.empty() && it.key() == "sources") continue;
      NumericLeaves(it.value(), path.empty() ? it.key() : path + "." + it.key(), out);
    }
  }
}

TEST(MachineConfig, EveryNumericValueHasASource) {
  const Json j = ShippedJson();
  std::vector<std::string> leaves;
  NumericLeaves(j, "", &leaves);
  EXPECT_GE(leaves.size(), 50u);
  ASSERT_TRUE(j.contains("sources"));
  const Json& sources = j["sources"];
  for (const std::string& leaf : leaves) {
    ASSERT_TRUE(sources.contains(leaf)) << "no sources entry for " << leaf;
    ASSERT_TRUE(sources[leaf].is_string()) << leaf;
    const std::string text = sources[leaf].get<std::string>();
    const bool spec = text.rfind("spec: ", 0) == 0;
    const bool assumption = text.rfind("assumption: ", 0) == 0;
    EXPECT_TRUE(spec || assumption) << leaf << ": " << text;
    EXPECT_GT(text.size(), 20u) << leaf << ": say why";
  }
  // And no stale entries.
  const std::set<std::string> leaf_set(leaves.begin(), leaves.end());
  for (auto it = sources.begin(); it != sources.end(); ++it) {
    EXPECT_EQ(leaf_set.count(it.key()), 1u) << "stale sources entry " << it.key();
  }
}

struct BadCase {
  const char* what;
  std::function<void(Json*)> mutate;
  StatusCode code;
  std::vector<std::string> message_parts;  // all must appear in the message
};

TEST(MachineConfig, RejectsBadInputNamingTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<BadCase> cases = {
      {"missing field",
       [](Json* j) { (*j)["boom"].erase("length"); },
       StatusCode::kNotFound,
       {"boom.length: missing"}},
      {"name too long for a log attribute",
       [](Json* j) { (*j)["name"] = std::string(257, 'm'); },
       StatusCode::kInvalidArgument,
       {"name: longer than 256 bytes"}},
      {"missing object",
       [](Json* j) { j->erase("hydraulics"); },
       StatusCode::kNotFound,
       {"hydraulics: missing"}},
      {"wrong type",
       [](Json* j) { (*j)["boom"]["length"] = "6.45"; },
       StatusCode::kInvalidArgument,
       {"boom.length: expected a number"}},
      {"wrong type of object",
       [](Json* j) { (*j)["hydraulics"] = 5; },
       StatusCode::kInvalidArgument,
       {"hydraulics: expected an object"}},
      {"wrong array size",
       [](Json* j) {
         (*j)["boom"]["foot_pivot"] = {0.45, 2.05, 0.0};
       },
       StatusCode::kInvalidArgument,
       {"boom.foot_pivot: expected an array of 2 numbers"}},
      {"NaN length",
       [nan](Json* j) { (*j)["arm"]["length"] = nan; },
       StatusCode::kInvalidArgument,
       {"arm.length: not a finite number"}},
      {"NaN in a point",
       [nan](Json* j) { (*j)["bucket_linkage"]["guide_pivot"][1] = nan; },
       StatusCode::kInvalidArgument,
       {"bucket_linkage.guide_pivot[1]: not a finite number"}},
      {"negative length",
       [](Json* j) { (*j)["arm"]["length"] = -3.2; },
       StatusCode::kInvalidArgument,
       {"arm.length: must be > 0"}},
      {"zero bore",
       [](Json* j) { (*j)["boom_cylinder"]["bore"] = 0.0; },
       StatusCode::kInvalidArgument,
       {"boom_cylinder.bore: must be > 0"}},
      {"rod = bore",
       [](Json* j) { (*j)["arm_cylinder"]["rod"] = 0.19; },
       StatusCode::kInvalidArgument,
       {"arm_cylinder.rod: must be < bore"}},
      {"rod > bore",
       [](Json* j) { (*j)["bucket_cylinder"]["rod"] = 0.2; },
       StatusCode::kInvalidArgument,
       {"bucket_cylinder.rod: must be < bore"}},
      {"min length = max",
       [](Json* j) { (*j)["bucket_cylinder"]["min_length"] = 3.32; },
       StatusCode::kInvalidArgument,
       {"bucket_cylinder.min_length: must be < max_length"}},
      {"count 0",
       [](Json* j) { (*j)["boom_cylinder"]["count"] = 0; },
       StatusCode::kInvalidArgument,
       {"boom_cylinder.count: must be in [1, 8]"}},
      {"count not integer",
       [](Json* j) { (*j)["boom_cylinder"]["count"] = 1.5; },
       StatusCode::kInvalidArgument,
       {"boom_cylinder.count: expected an integer"}},
      {"joint min > max",
       [](Json* j) { (*j)["joint_limits"]["arm"]["min"] = -0.5; },
       StatusCode::kInvalidArgument,
       {"joint_limits.arm: min must be < max"}},
      {"joint limit beyond pi",
       [](Json* j) { (*j)["joint_limits"]["bucket"]["min"] = -3.5; },
       StatusCode::kInvalidArgument,
       {"joint_limits.bucket.min: must be in [-pi, pi]"}},
      {"arm range through 0",
       [](Json* j) { (*j)["joint_limits"]["arm"]["max"] = 0.1; },
       StatusCode::kInvalidArgument,
       {"joint_limits.arm: range must not contain 0"}},
      {"unknown field",
       [](Json* j) { (*j)["boom"]["lenght"] = 6.45; },
       StatusCode::kInvalidArgument,
       {"boom.lenght: unknown field"}},
      {"unknown top-level field",
       [](Json* j) { (*j)["swing"] = Json::object(); },
       StatusCode::kInvalidArgument,
       {"swing: unknown field"}},
      {"another xcv file (a model given for the machine config)",
       [](Json* j) {
         (*j)["format"] = "xcv-model";
         (*j)["digest"] = "0";
       },
       StatusCode::kInvalidArgument,
       {"format: \"xcv-model\": this is an xcv-model file, not a machine config"}},
      {"rod end on the bucket cylinder",
       [](Json* j) {
         (*j)["bucket_cylinder"]["rod_end"] = {0.0, 0.0};
       },
       StatusCode::kInvalidArgument,
       {"bucket_cylinder.rod_end: unknown field"}},
      {"tooth not the tooth tip",
       [](Json* j) {
         (*j)["bucket"]["tooth"] = {1.80, 0.0};
       },
       StatusCode::kInvalidArgument,
       {"bucket.tooth: must be the tooth tip"}},
      {"degenerate triangle",
       [](Json* j) {
         (*j)["bucket"]["heel"] = {0.825, 0.375};
       },
       StatusCode::kInvalidArgument,
       {"bucket: collision triangle"}},
      {"branch 0",
       [](Json* j) { (*j)["bucket_linkage"]["branch"] = 0; },
       StatusCode::kInvalidArgument,
       {"bucket_linkage.branch: must be 1 or -1"}},
      {"tank >= relief",
       [](Json* j) { (*j)["hydraulics"]["tank_pressure"] = 40e6; },
       StatusCode::kInvalidArgument,
       {"hydraulics.tank_pressure: must be < main_relief_pressure"}},
      {"negative mass",
       [](Json* j) { (*j)["mass_priors"]["arm"]["mass"] = -1800.0; },
       StatusCode::kInvalidArgument,
       {"mass_priors.arm.mass: must be > 0"}},
      {"zero inertia",
       [](Json* j) { (*j)["mass_priors"]["bucket"]["inertia"] = 0.0; },
       StatusCode::kInvalidArgument,
       {"mass_priors.bucket.inertia: must be > 0"}},
      // Plausibility bounds (finite but absurd magnitudes).
      {"huge mass",
       [](Json* j) { (*j)["mass_priors"]["boom"]["mass"] = 1e300; },
       StatusCode::kInvalidArgument,
       {"mass_priors.boom.mass: must be < 1e+06 kg (plausibility bound), got 1e+300"}},
      {"huge inertia",
       [](Json* j) { (*j)["mass_priors"]["arm"]["inertia"] = 1e8; },
       StatusCode::kInvalidArgument,
       {"mass_priors.arm.inertia: must be < 1e+08 kg m^2"}},
      {"huge centre of mass",
       [](Json* j) {
         (*j)["mass_priors"]["arm"]["com"] = {1e300, 0.0};
       },
       StatusCode::kInvalidArgument,
       {"mass_priors.arm.com[0]: must be within +-100 m (plausibility bound), got 1e+300"}},
      {"centre of mass far below",
       [](Json* j) {
         (*j)["mass_priors"]["bucket"]["com"] = {0.8, -100.0};
       },
       StatusCode::kInvalidArgument,
       {"mass_priors.bucket.com[1]: must be within +-100 m"}},
      {"huge relief pressure",
       [](Json* j) { (*j)["hydraulics"]["main_relief_pressure"] = 3.43e15; },
       StatusCode::kInvalidArgument,
       {"hydraulics.main_relief_pressure: must be < 1e+08 Pa"}},
      // Unit mistakes: the relief in bar (and the tank left in Pa: the relief is named, not the
      // tank), a bore in cm, a payload in tonnes, a capacity in litres or too small for the
      // payload.
      {"relief pressure in bar",
       [](Json* j) { (*j)["hydraulics"]["main_relief_pressure"] = 343.0; },
       StatusCode::kInvalidArgument,
       {"hydraulics.main_relief_pressure: must be >= 1e+06 Pa (plausibility bound: in Pa, not "
        "bar, kPa or MPa), got 343"}},
      {"bore in cm",
       [](Json* j) { (*j)["boom_cylinder"]["bore"] = 15.0; },
       StatusCode::kInvalidArgument,
       {"boom_cylinder.bore: must be < 1 m (plausibility bound: in m, not cm or mm), got 15"}},
      {"payload in tonnes",
       [](Json* j) { (*j)["bucket"]["rated_payload"] = 3.4; },
       StatusCode::kInvalidArgument,
       {"bucket.rated_payload: 3.4 kg in 1.9 m^3 is 1.78947 kg/m^3, no soil's density (500 to "
        "4000 kg/m^3"}},
      {"capacity in litres",
       [](Json* j) { (*j)["bucket"]["rated_capacity"] = 1900.0; },
       StatusCode::kInvalidArgument,
       {"bucket.rated_capacity: must be < 100 m^3"}},
      {"capacity too small for the payload",
       [](Json* j) { (*j)["bucket"]["rated_capacity"] = 0.5; },
       StatusCode::kInvalidArgument,
       {"bucket.rated_payload: 3400 kg in 0.5 m^3 is 6800 kg/m^3"}},
      {"huge boom",
       [](Json* j) { (*j)["boom"]["length"] = 645.0; },
       StatusCode::kInvalidArgument,
       {"boom.length: must be < 100 m"}},
      {"huge bore",
       [](Json* j) { (*j)["arm_cylinder"]["bore"] = 1e200; },
       StatusCode::kInvalidArgument,
       {"arm_cylinder.bore: must be < 100 m"}},
      {"far cylinder base",
       [](Json* j) {
         (*j)["boom_cylinder"]["base"] = {0.85, 1e9};
       },
       StatusCode::kInvalidArgument,
       {"boom_cylinder.base[1]: must be within +-100 m"}},
      {"far linkage pin",
       [](Json* j) {
         (*j)["bucket_linkage"]["push_pin"] = {-1e3, 0.39};
       },
       StatusCode::kInvalidArgument,
       {"bucket_linkage.push_pin[0]: must be within +-100 m"}},
      {"priors that fold beyond the dynamics' bounds",
       [](Json* j) {
         (*j)["mass_priors"]["boom"]["mass"] = 9.9e5;
         (*j)["mass_priors"]["boom"]["com"] = {99.0, 0.0};
       },
       StatusCode::kInvalidArgument,
       {"mass_priors: the base parameters of the priors are not valid dynamics: "
        "parameters.boom.j: "}},
      {"huge payload",
       [](Json* j) { (*j)["bucket"]["rated_payload"] = 3.4e6; },
       StatusCode::kInvalidArgument,
       {"bucket.rated_payload: must be < 1e+06 kg"}},
      {"huge capacity",
       [](Json* j) { (*j)["bucket"]["rated_capacity"] = 190.0; },
       StatusCode::kInvalidArgument,
       {"bucket.rated_capacity: must be < 100 m^3"}},
      {"empty name",
       [](Json* j) { (*j)["name"] = ""; },
       StatusCode::kInvalidArgument,
       {"name: must not be empty"}},
      // Consistency between joint limits and cylinder strokes.
      {"boom range beyond the stroke",
       [](Json* j) { (*j)["boom_cylinder"]["max_length"] = 3.3; },
       StatusCode::kInvalidArgument,
       {"joint_limits.boom: boom_cylinder length", "outside its stroke", "boom = ", " deg"}},
      {"arm range beyond the stroke",
       [](Json* j) { (*j)["joint_limits"]["arm"]["min"] = -170.0 * kPi / 180.0; },
       StatusCode::kInvalidArgument,
       {"joint_limits.arm: arm_cylinder length", "outside its stroke", "arm = -170.00 deg"}},
      {"bucket range beyond the stroke",
       [](Json* j) { (*j)["bucket_cylinder"]["min_length"] = 2.1; },
       StatusCode::kInvalidArgument,
       {"joint_limits.bucket: bucket_cylinder length", "outside its stroke", "bucket = "}},
      {"four-bar cannot close",
       [](Json* j) {
         (*j)["bucket_linkage"]["push_length"] = 1.6;
         (*j)["bucket_cylinder"]["min_length"] = 0.5;
         (*j)["bucket_cylinder"]["max_length"] = 10.0;
       },
       StatusCode::kInvalidArgument,
       {"joint_limits.bucket: the bucket four-bar has no real solution at bucket = -145.00 deg"}},
      {"four-bar near a dead point",
       [](Json* j) {
         (*j)["bucket_linkage"]["push_length"] = 1.08;
         (*j)["bucket_cylinder"]["min_length"] = 0.5;
         (*j)["bucket_cylinder"]["max_length"] = 10.0;
       },
       StatusCode::kInvalidArgument,
       {"joint_limits.bucket: the bucket four-bar is near a dead point at bucket = ",
        "transmission angle"}},
      {"cylinder through its dead centre",
       [](Json* j) {
         (*j)["boom_cylinder"]["rod_end"] = {2.8, -1.2};
         (*j)["boom_cylinder"]["min_length"] = 0.5;
         (*j)["boom_cylinder"]["max_length"] = 10.0;
       },
       StatusCode::kInvalidArgument,
       {"joint_limits.boom: boom_cylinder length is not strictly monotonic", "boom = "}},
      // Provenance.
      {"stale source",
       [](Json* j) { (*j)["sources"]["boom.width"] = "assumption: x"; },
       StatusCode::kInvalidArgument,
       {"sources.boom.width: names no numeric field"}},
      {"source without kind",
       [](Json* j) { (*j)["sources"]["boom.length"] = "6.45 m"; },
       StatusCode::kInvalidArgument,
       {"sources.boom.length: must start with"}},
      {"source not a string",
       [](Json* j) { (*j)["sources"]["boom.length"] = 6.45; },
       StatusCode::kInvalidArgument,
       {"sources.boom.length: expected a string"}},
  };
  const Json good = ShippedJson();
  MachineConfig ok_config;
  ASSERT_TRUE(ParseMachineConfig(good, "shipped.json", &ok_config).ok());
  for (const BadCase& bc : cases) {
    Json j = good;
    bc.mutate(&j);
    MachineConfig c;
    const Status s = ParseMachineConfig(j, "bad.json", &c);
    ASSERT_FALSE(s.ok()) << bc.what;
    EXPECT_EQ(s.code(), bc.code) << bc.what << ": " << s.ToString();
    EXPECT_EQ(s.message().rfind("bad.json: ", 0), 0u) << bc.what << ": " << s.message();
    for (const std::string& part : bc.message_parts) {
      EXPECT_NE(s.message().find(part), std::string::npos)
          << bc.what << ": expected \"" << part << "\" in \"" << s.message() << "\"";
    }
  }
}

// The plausibility bounds are far from the shipped machine: a real front never meets them.
TEST(MachineConfig, ShippedValuesAreWellInsideThePlausibilityBounds) {
  MachineConfig c;
  ASSERT_TRUE(LoadMachineConfig(kShipped, &c).ok());
  double longest = 0.0;  // every length and coordinate of the geometry
  const Json j = MachineConfigToJson(c);
  for (const char* section : {"boom", "arm", "bucket", "boom_cylinder", "arm_cylinder",
                              "bucket_cylinder", "bucket_linkage"}) {
    for (auto it = j[section].begin(); it != j[section].end(); ++it) {
      if (it.key() == "count" || it.key() == "branch" || it.key().rfind("rated_", 0) == 0) continue;
      if (it->is_number()) longest = std::max(longest, std::abs(it->get<double>()));
      if (it->is_array()) {
        for (const Json& v : *it) longest = std::max(longest, std::abs(v.get<double>()));
      }
    }
  }
  EXPECT_EQ(longest, 6.45);  // the boom
  EXPECT_LT(longest, kMachineMaxLength / 10.0);
  // The lower bounds (unit mistakes) as far from it.
  EXPECT_GT(c.hydraulics.main_relief_pressure, 10.0 * kMachineMinReliefPressure);
  for (const CylinderSpec* cyl : {&c.boom_cylinder, &c.arm_cylinder, &c.bucket_cylinder}) {
    EXPECT_LT(cyl->bore, kMachineMaxBore / 5.0);
  }
  const double density = c.bucket.rated_payload / c.bucket.rated_capacity;
  EXPECT_GT(density, 3.0 * kMachineMinPayloadDensity);
  EXPECT_LT(density, kMachineMaxPayloadDensity / 2.0);
  for (const LinkMass* m : {&c.mass_priors.boom, &c.mass_priors.arm, &c.mass_priors.bucket}) {
    EXPECT_LT(m->mass, kMachineMaxMass / 100.0);
    EXPECT_LT(m->inertia, kMachineMaxInertia / 1000.0);
    EXPECT_LT(m->com.cwiseAbs().maxCoeff(), kMachineMaxLength / 10.0);
  }
  EXPECT_LT(c.bucket.rated_payload, kMachineMaxMass / 100.0);
  EXPECT_LT(c.bucket.rated_capacity, kMachineMaxVolume / 10.0);
  EXPECT_LT(c.hydraulics.main_relief_pressure, kMachineMaxPressure / 2.0);
}

TEST(MachineConfig, SourcesAreOptional) {
  Json j = ShippedJson();
  j.erase("sources");
  MachineConfig c;
  const Status s = ParseMachineConfig(j, "<memory>", &c);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c.sources.empty());
  EXPECT_FALSE(MachineConfigToJson(c).contains("sources"));
}

std::string WriteTemp(const std::string& name, const std::string& content) {
  const std::string path = ::testing::TempDir() + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  EXPECT_NE(f, nullptr);
  if (f != nullptr) {
    std::fwrite(content.data(), 1, content.size(), f);
    std::fclose(f);
  }
  return path;
}

TEST(MachineConfig, LoaderErrorsNameTheFile) {
  MachineConfig c;
  const std::string missing = ::testing::TempDir() + "no_such_machine.json";
  Status s = LoadMachineConfig(missing, &c);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find(missing), std::string::npos) << s.message();

  std::string text;
  ASSERT_TRUE(ReadTextFile(kShipped, &text).ok());
  const std::string truncated =
      WriteTemp("truncated_machine.json", text.substr(0, text.size() / 2));
  s = LoadMachineConfig(truncated, &c);
  EXPECT_EQ(s.code(), StatusCode::kParseError);
  EXPECT_NE(s.message().find(truncated), std::string::npos) << s.message();

  Json j = ShippedJson();
  j["bucket_cylinder"]["bore"] = -0.17;
  const std::string bad = WriteTemp("bad_machine.json", DumpJson(j, 2));
  s = LoadMachineConfig(bad, &c);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), bad + ": bucket_cylinder.bore: must be > 0");

  const std::string not_object = WriteTemp("array_machine.json", "[1, 2]");
  s = LoadMachineConfig(not_object, &c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(not_object), std::string::npos) << s.message();
}

TEST(MachineConfig, AreasDoNotAllocate) {
  MachineConfig c;
  ASSERT_TRUE(LoadMachineConfig(kShipped, &c).ok());
  xcv::testing::AllocationGuard g;
  const double a = c.boom_cylinder.HeadArea() + c.boom_cylinder.RodArea();
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_GT(a, 0.0);
}

}  // namespace
}  // namespace xcv
