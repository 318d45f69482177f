// How the stores keep an agent's answers and history records
// (api::agent_stored, CBOR): every value comes back as the same JSON text
// dump() writes and the same numbers, bit for bit, on a real agent's loop
// and on values chosen to break a hand-written JSON writer.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "agents/paper_agent.hpp"
#include "efeplan/agent.hpp"
#include "efeplan/api/agents.hpp"
#include "efeplan/api/api.hpp"

namespace {

using efeplan::api::agent_stored;
using efeplan::api::agent_stored_json;
using efeplan::api::agent_stored_text;
using efeplan::api::json;

// The same bits, also for -0.0 against 0.0.
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void expect_round_trip(const json& j) {
  const std::string stored = agent_stored(j);
  EXPECT_EQ(agent_stored_text(stored), efeplan::api::dump(j)) << j.dump();
  EXPECT_EQ(agent_stored_json(stored), j) << j.dump();
}

// The paper's agent (the load client's request, bench/agents) over 30 steps, observations
// from the mean's own sensor reading: each step's answer and record come
// back as their text, and the state read from the stored record is the
// state the step left, every number's bits equal.
TEST(AgentStored, ARealLoopsAnswersAndRecordsComeBackExactly) {
  const json request = json::parse(efeplan::bench::kPaperAgentRequest);
  const efeplan::api::AgentSpec spec = efeplan::api::parse_agent(request, efeplan::api::Limits{});
  efeplan::AgentState state;
  efeplan::PlanResult first;
  ASSERT_TRUE(efeplan::agent_start(spec.core, spec.initial_belief, state, first).ok());
  expect_round_trip(efeplan::api::agent_created_record(spec, state, first));
  for (int k = 1; k <= 30; ++k) {
    const double angle = 0.3 * k;
    const json body = {{"index", k},
                       {"observation", {1.0 + 0.01 * k, std::sin(angle)}},
                       {"true_state", {0.1 * k, -1.0 + 0.05 * k, 0.0, 0.0}},
                       {"response", "full"}};
    const efeplan::api::AgentStepRequest in = efeplan::api::parse_agent_step(body, spec);
    efeplan::AgentStepResult result;
    efeplan::AgentState next;
    ASSERT_TRUE(efeplan::agent_step(spec.core, state, in.input, result, next).ok()) << k;
    expect_round_trip(efeplan::api::agent_step_json(spec, in, result, next));
    const json record = efeplan::api::agent_step_record(spec, in, result, next);
    expect_round_trip(record);
    const std::string stored = agent_stored(record);
    EXPECT_LT(stored.size(), efeplan::api::dump(record).size() * 7 / 10) << k;
    const efeplan::AgentState back =
        efeplan::api::agent_state_from_record(agent_stored_json(stored));
    EXPECT_EQ(back.index, next.index);
    for (Eigen::Index i = 0; i < next.belief.mean.size(); ++i) {
      EXPECT_TRUE(same_bits(back.belief.mean(i), next.belief.mean(i))) << k << " mean " << i;
      for (Eigen::Index j = 0; j < next.belief.cov.cols(); ++j) {
        EXPECT_TRUE(same_bits(back.belief.cov(i, j), next.belief.cov(i, j))) << k;
      }
    }
    ASSERT_EQ(back.plan.rows(), next.plan.rows());
    ASSERT_EQ(back.plan.cols(), next.plan.cols());
    for (Eigen::Index i = 0; i < next.plan.size(); ++i) {
      EXPECT_TRUE(same_bits(back.plan.data()[i], next.plan.data()[i])) << k << " plan " << i;
    }
    for (Eigen::Index i = 0; i < next.control.size(); ++i) {
      EXPECT_TRUE(same_bits(back.control(i), next.control(i))) << k;
    }
    state = next;
  }
}

// Numbers at the edges of double and of CBOR's encodings (half and single
// floats where exact, 64-bit integers both signs), strings that need
// escapes or are not UTF-8, empty and nested containers.
TEST(AgentStored, EdgeValuesComeBackAsDumpWritesThem) {
  const double denormal = std::numeric_limits<double>::denorm_min();
  json j = {
      {"zero", 0.0},
      {"negative_zero", -0.0},
      {"half", 0.5},
      {"single", 1.0000001192092896},
      {"third", 1.0 / 3.0},
      {"tiny", denormal},
      {"huge", std::numeric_limits<double>::max()},
      {"lowest", std::numeric_limits<double>::lowest()},
      {"integral_double", 2.0},
      {"exponent", 1e-7},
      {"int", -9007199254740993LL},
      {"int_min", std::numeric_limits<int64_t>::min()},
      {"uint_max", std::numeric_limits<uint64_t>::max()},
      {"small_int", 23},
      {"text", "plain ascii"},
      {"escapes", "quote \" backslash \\ newline \n tab \t bell \x07 del \x7f"},
      {"unicode", "\u00fcn\u00efc\u00f6de \u20ac \U0001F916"},
      {"not_utf8", std::string("bad \xff\xfe byte")},
      {"", "empty key"},
      {"empty_object", json::object()},
      {"empty_array", json::array()},
      {"nested", {{"a", {1, {2, {3, json::array()}}}}, {"b", nullptr}, {"c", true}, {"d", false}}},
  };
  expect_round_trip(j);
  const std::string stored = agent_stored(j);
  EXPECT_TRUE(same_bits(agent_stored_json(stored)["negative_zero"].get<double>(), -0.0));
  EXPECT_TRUE(same_bits(agent_stored_json(stored)["tiny"].get<double>(), denormal));
}

TEST(AgentStored, TextRowsPassThroughAndBrokenBytesAreRefused) {
  const std::string text = R"({"index":1,"x":[1.5,null]})";
  EXPECT_EQ(agent_stored_text(text), text);
  EXPECT_EQ(agent_stored_json(text), json::parse(text));
  EXPECT_THROW((void)agent_stored_text(std::string("\xa1\x61", 2)), std::exception);  // cut off
  EXPECT_THROW((void)agent_stored_text(std::string("\xff\x00", 2)), std::exception);
  const std::string stored = agent_stored(json{{"a", 1}});
  EXPECT_THROW((void)agent_stored_text(stored + "x"), std::exception);  // trailing bytes
  EXPECT_THROW((void)agent_stored(json{{"nan", std::nan("")}}), std::logic_error);
}

}  // namespace
