// UniqueFd closes what it owns exactly once: on destruction, on reset, on the
// move-assignment that replaces it; release() hands the descriptor over.

#include "common/unique_fd.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <utility>

namespace hilstand {
namespace {

bool is_open(int fd) { return ::fcntl(fd, F_GETFD) != -1; }

int open_null() {
  const int fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  EXPECT_GE(fd, 0);
  return fd;
}

TEST(UniqueFd, ClosesOnDestructionAndReset) {
  int raw = -1;
  {
    UniqueFd fd(open_null());
    raw = fd.get();
    EXPECT_TRUE(fd.valid());
    EXPECT_TRUE(is_open(raw));
  }
  EXPECT_FALSE(is_open(raw));

  UniqueFd fd(open_null());
  raw = fd.get();
  fd.reset();
  EXPECT_FALSE(fd);
  EXPECT_FALSE(is_open(raw));
}

TEST(UniqueFd, MovesOwnershipAndClosesWhatAnAssignmentReplaces) {
  UniqueFd a(open_null());
  const int first = a.get();
  UniqueFd b(std::move(a));
  EXPECT_FALSE(a.valid());  // a moved-from UniqueFd is empty by contract
  EXPECT_EQ(b.get(), first);
  EXPECT_TRUE(is_open(first));

  UniqueFd c(open_null());
  const int second = c.get();
  c = std::move(b);
  EXPECT_FALSE(is_open(second));
  EXPECT_EQ(c.get(), first);
  EXPECT_TRUE(is_open(first));
}

TEST(UniqueFd, ReleaseHandsTheDescriptorOverUnclosed) {
  int raw = -1;
  {
    UniqueFd fd(open_null());
    raw = fd.release();
    EXPECT_FALSE(fd.valid());
  }
  EXPECT_TRUE(is_open(raw));
  ::close(raw);
}

}  // namespace
}  // namespace hilstand
