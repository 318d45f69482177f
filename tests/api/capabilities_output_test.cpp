// GET /v1/capabilities' machine-readable sensor outputs ("output": names,
// angles, per_station), against the sensors the registry builds: the
// dimension and the angle outputs the dashboard lays R and the goal out by.
#include "api_test_support.hpp"
#include "efeplan/sensor.hpp"
#include "../planner/plugin_support.hpp"

using namespace efeplan_api_test;
namespace api = efeplan::api;

TEST(CapabilitiesOutput, NamesAndAnglesMatchTheBuiltSensor) {
  const json c = api::capabilities();
  ASSERT_EQ(c["sensors"].size(), efeplan::sensor_types().size());
  for (std::size_t i = 0; i < c["sensors"].size(); ++i) {
    const efeplan::SensorType& t = *efeplan::sensor_types()[i];
    const json& out = c["sensors"][i]["output"];
    ASSERT_TRUE(out.is_object()) << t.name;
    const efeplan::Model m = plugin_test::example_model(t);
    const int stations = out["per_station"].get<bool>() ? m.sensor.num_stations() : 1;
    const auto per = out["names"].size();
    ASSERT_EQ(out["angles"].size(), per) << t.name;
    ASSERT_EQ(static_cast<int>(per) * stations, m.sensor.dim()) << t.name;
    for (int k = 0; k < m.sensor.dim(); ++k) {
      EXPECT_EQ(out["angles"][static_cast<std::size_t>(k) % per].get<bool>(), m.sensor.is_angle(k))
          << t.name << " output " << k;
    }
    for (const json& n : out["names"]) {
      const std::string s = n.get<std::string>();
      EXPECT_FALSE(s.empty()) << t.name;
      EXPECT_EQ(s.find("(angle)"), std::string::npos) << t.name;
    }
  }
  // The paper's sensor, by name.
  EXPECT_EQ(c["sensors"][0]["output"].is_null(), false);
  for (const json& s : c["sensors"]) {
    if (s["name"] == "beacons") {
      EXPECT_EQ(s["output"]["names"], json::array({"range", "bearing"}));
      EXPECT_EQ(s["output"]["per_station"], true);
    }
    if (s["name"] == "range_bearing_elevation") {
      EXPECT_EQ(s["output"]["names"], json::array({"range", "azimuth", "elevation"}));
      EXPECT_EQ(s["output"]["angles"], json::array({false, true, true}));
    }
  }
}
