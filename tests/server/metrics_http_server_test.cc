// The metrics endpoint: IPv4, IPv6 and dual stack, and no peer (slow,
// silent or many) can keep a scrape from being answered.
#include "server/metrics_http_server.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <prometheus/counter.h>
#include <prometheus/registry.h>
#include <unistd.h>

#include <vector>

#include "absl/time/clock.h"
#include "tests/testing/http_get.h"

namespace persona::server {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

std::shared_ptr<prometheus::Registry> RegistryWithACounter() {
  auto registry = std::make_shared<prometheus::Registry>();
  prometheus::BuildCounter().Name("persona_test_total").Help("A test counter").Register(*registry).Add({}).Increment();
  return registry;
}

void ExpectScrape(const std::string& address, int port) {
  absl::StatusOr<std::string> response = testing::HttpGet(address, port, "/metrics");
  ASSERT_TRUE(response.ok()) << address << ": " << response.status();
  EXPECT_THAT(*response, StartsWith("HTTP/1.1 200 OK")) << address;
  EXPECT_THAT(*response, HasSubstr("persona_test_total 1")) << address;
}

TEST(MetricsHttpServerTest, ServesIpv4Ipv6AndBothOnTheWildcard) {
  auto v4 = MetricsHttpServer::Start("127.0.0.1", 0, RegistryWithACounter());
  ASSERT_TRUE(v4.ok()) << v4.status();
  ExpectScrape("127.0.0.1", (*v4)->port());
  auto v6 = MetricsHttpServer::Start("::1", 0, RegistryWithACounter());
  ASSERT_TRUE(v6.ok()) << v6.status();
  ExpectScrape("::1", (*v6)->port());
  auto dual = MetricsHttpServer::Start("::", 0, RegistryWithACounter());
  ASSERT_TRUE(dual.ok()) << dual.status();
  ExpectScrape("::1", (*dual)->port());
  ExpectScrape("127.0.0.1", (*dual)->port());
  EXPECT_THAT(MetricsHttpServer::Start("localhost:9", 0, RegistryWithACounter()).status().message(),
              HasSubstr("not an IPv4 or IPv6 address"));
}

// A peer that sends its request a byte at a time does not hold up a scrape
// that arrives after it, and is itself still answered when it finishes.
TEST(MetricsHttpServerTest, ASlowPeerDoesNotHoldUpOtherScrapes) {
  auto server = MetricsHttpServer::Start("127.0.0.1", 0, RegistryWithACounter());
  ASSERT_TRUE(server.ok()) << server.status();
  const int port = (*server)->port();
  absl::StatusOr<int> slow = testing::ConnectTcp("127.0.0.1", port);
  ASSERT_TRUE(slow.ok()) << slow.status();
  const std::string request = "GET /metrics HTTP/1.1\r\n\r\n";
  ASSERT_TRUE(testing::SendBytes(*slow, request.substr(0, 5)).ok());
  for (int i = 0; i < 3; ++i) ExpectScrape("127.0.0.1", port);
  for (size_t i = 5; i < request.size(); ++i) ASSERT_TRUE(testing::SendBytes(*slow, request.substr(i, 1)).ok());
  EXPECT_THAT(testing::ReadToClose(*slow), StartsWith("HTTP/1.1 200 OK"));
  close(*slow);
}

// A peer that never finishes its request is cut at the exchange deadline.
TEST(MetricsHttpServerTest, APeerThatNeverFinishesIsCutAtTheDeadline) {
  MetricsHttpOptions options;
  options.exchange_deadline = absl::Milliseconds(300);
  auto server = MetricsHttpServer::Start("127.0.0.1", 0, RegistryWithACounter(), options);
  ASSERT_TRUE(server.ok()) << server.status();
  absl::StatusOr<int> trickle = testing::ConnectTcp("127.0.0.1", (*server)->port());
  ASSERT_TRUE(trickle.ok()) << trickle.status();
  ASSERT_TRUE(testing::SendBytes(*trickle, "GET /metr").ok());
  // The server closes it without an answer; ReadToClose returns at the close
  // (its own receive timeout, 10 s, would mean the server kept it open).
  const absl::Time start = absl::Now();
  EXPECT_EQ(testing::ReadToClose(*trickle), "");
  EXPECT_LT(absl::Now() - start, absl::Seconds(9)) << "the connection was never cut";
  close(*trickle);
  ExpectScrape("127.0.0.1", (*server)->port());
}

// More idle connections than the bound: the oldest make way for a scrape.
TEST(MetricsHttpServerTest, IdleConnectionsBeyondTheBoundMakeWayForAScrape) {
  MetricsHttpOptions options;
  options.max_connections = 3;
  auto server = MetricsHttpServer::Start("127.0.0.1", 0, RegistryWithACounter(), options);
  ASSERT_TRUE(server.ok()) << server.status();
  std::vector<int> idle;
  for (int i = 0; i < 6; ++i) {
    absl::StatusOr<int> fd = testing::ConnectTcp("127.0.0.1", (*server)->port());
    ASSERT_TRUE(fd.ok()) << fd.status();
    idle.push_back(*fd);
  }
  ExpectScrape("127.0.0.1", (*server)->port());
  for (int fd : idle) close(fd);
}

}  // namespace
}  // namespace persona::server
