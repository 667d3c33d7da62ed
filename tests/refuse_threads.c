/* LD_PRELOAD shim for tests/cli_hostile.sh: pthread_create fails with EAGAIN after
 * BBOXPRED_THREADS_ALLOWED successful calls, as it does under `ulimit -u` or a cgroup's
 * pids.max (which root does not get in a test sandbox). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>

static atomic_int made;

int pthread_create(pthread_t* t, const pthread_attr_t* a, void* (*f)(void*), void* arg) {
  static int (*real)(pthread_t*, const pthread_attr_t*, void* (*)(void*), void*);
  if (!real) real = (int (*)(pthread_t*, const pthread_attr_t*, void* (*)(void*), void*))dlsym(RTLD_NEXT, "pthread_create");
  const char* allowed = getenv("BBOXPRED_THREADS_ALLOWED");
  if (allowed && atomic_fetch_add(&made, 1) >= atoi(allowed)) return EAGAIN;
  return real(t, a, f, arg);
}
