// TLS and mutual TLS on persona-server, with certificates made by openssl
// at test time (a CA, a server certificate for 127.0.0.1, a client one).
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "core/util/file_io.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/server_app.h"
#include "tests/testing/fake_gesture_model.h"
#include "tests/testing/fixtures.h"

namespace persona::server {
namespace {

bool Shell(const std::string& command) { return std::system(command.c_str()) == 0; }

class TlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!Shell("command -v openssl > /dev/null")) GTEST_SKIP() << "openssl is not installed";
    dir_ = testing::MakeTempDir("tls");
    const std::string d = dir_;
    const std::string quiet = " > /dev/null 2>&1";
    ASSERT_TRUE(Shell("openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=persona-test-ca -keyout " + d +
                    "/ca.key -out " + d + "/ca.pem" + quiet));
    for (const std::string name : {"server", "client"}) {
      ASSERT_TRUE(Shell("openssl req -newkey rsa:2048 -nodes -subj /CN=" + name + " -keyout " + d + "/" + name +
                      ".key -out " + d + "/" + name + ".csr" + quiet));
      ASSERT_TRUE(Shell("printf 'subjectAltName=IP:127.0.0.1,DNS:localhost' > " + d + "/" + name + ".ext"));
      ASSERT_TRUE(Shell("openssl x509 -req -days 2 -in " + d + "/" + name + ".csr -CA " + d + "/ca.pem -CAkey " + d +
                      "/ca.key -CAcreateserial -extfile " + d + "/" + name + ".ext -out " + d + "/" + name +
                      ".pem" + quiet));
    }
  }

  std::unique_ptr<ServerApp> Start(bool require_client_certificate) {
    ServerOptions options;
    options.listen_address = "127.0.0.1";
    options.port = 0;
    options.metrics_port = -1;
    options.tls_cert_path = dir_ + "/server.pem";
    options.tls_key_path = dir_ + "/server.key";
    if (require_client_certificate) options.tls_client_ca_path = dir_ + "/ca.pem";
    auto app = ServerApp::Start(options, std::make_unique<testing::FakeGestureModel>());
    EXPECT_TRUE(app.ok()) << app.status();
    return app.ok() ? *std::move(app) : nullptr;
  }

  grpc::Status Info(int port, bool with_client_certificate) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = *ReadFileToString(dir_ + "/ca.pem");
    if (with_client_certificate) {
      ssl.pem_cert_chain = *ReadFileToString(dir_ + "/client.pem");
      ssl.pem_private_key = *ReadFileToString(dir_ + "/client.key");
    }
    auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::SslCredentials(ssl));
    auto stub = persona::v1::GestureService::NewStub(channel);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    persona::v1::ModelInfo info;
    return stub->GetModelInfo(&context, {}, &info);
  }

  std::string dir_;
};

TEST_F(TlsTest, ServesOverTlsAndRefusesPlaintext) {
  auto app = Start(/*require_client_certificate=*/false);
  ASSERT_NE(app, nullptr);
  EXPECT_TRUE(Info(app->grpc_port(), false).ok());
  auto plaintext = grpc::CreateChannel(absl::StrCat("127.0.0.1:", app->grpc_port()), grpc::InsecureChannelCredentials());
  auto stub = persona::v1::GestureService::NewStub(plaintext);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  persona::v1::ModelInfo info;
  EXPECT_FALSE(stub->GetModelInfo(&context, {}, &info).ok());
}

TEST_F(TlsTest, MutualTlsRequiresAClientCertificateFromTheCa) {
  auto app = Start(/*require_client_certificate=*/true);
  ASSERT_NE(app, nullptr);
  EXPECT_TRUE(Info(app->grpc_port(), /*with_client_certificate=*/true).ok());
  EXPECT_FALSE(Info(app->grpc_port(), /*with_client_certificate=*/false).ok());
}

}  // namespace
}  // namespace persona::server
