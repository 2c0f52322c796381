// The committed firmware header models/dx380lc.h against the committed JSON model
// models/dx380lc.json (scripts/run.sh --ship writes both): the header builds, passes its
// self-check and holds the same payload, bucket schedule included. A re-shipped JSON without its
// header fails here.
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "xcv/model_data.h"
#include "xcv/model_file.h"

#include "dx380lc.h"

namespace xcv {
namespace {

TEST(ShippedHeader, SamePayloadAsTheShippedJsonModel) {
  Model header, json;
  const Status hs = ModelFromData(xcv_model::kModelData, &header);
  ASSERT_TRUE(hs.ok()) << hs.ToString();
  const Status js = ReadModel(XCV_SOURCE_DIR "/models/dx380lc.json", &json);
  ASSERT_TRUE(js.ok()) << js.ToString();
  EXPECT_EQ(ModelPayloadDigest(header), ModelPayloadDigest(json));
  EXPECT_EQ(SerializeModel(header), SerializeModel(json));
  const BucketSchedule& a = header.trajectory.bucket_schedule;
  const BucketSchedule& b = json.trajectory.bucket_schedule;
  ASSERT_EQ(a.knots, b.knots);
  EXPECT_GE(a.knots, 2);  // the shipped model carries the experts' schedule
  for (int k = 0; k < a.knots; ++k) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(a.coefficients(k, c), b.coefficients(k, c),
                  1e-12 * std::max(1.0, std::abs(b.coefficients(k, c))));
    }
  }
}

}  // namespace
}  // namespace xcv
