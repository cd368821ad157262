/*
 * The calls libcamera 0.0.3 makes to find and drive a UVC camera, interposed in the test
 * process (as gpio_uapi/uapi_shim.c does for libgpiod): open/close/ioctl of the media
 * controller, the raw syscall()s it uses for the V4L2 node (SYS_openat, SYS_ioctl), stat of the
 * nodes, realpath of the sysfs device link, lockf of the media fd. Exported from the executable
 * (ENABLE_EXPORTS), they take precedence over libc's for libcamera.so. The fallbacks are raw
 * system calls (relicscanRawSyscall): syscall() itself is interposed here.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

int relicscanFakeUvcOpen(const char *path, int *ret);
int relicscanFakeUvcClose(int fd, int *ret);
int relicscanFakeUvcIoctl(int fd, unsigned long request, void *arg, int *ret);
int relicscanFakeUvcStat(const char *path, void *st, int *ret);
int relicscanFakeUvcRealpath(const char *path, char *resolved, char **ret);
int relicscanFakeUvcLockf(int fd, int *ret);

long relicscanRawSyscall(long n, long a, long b, long c, long d, long e, long f)
{
	long ret;
#if defined(__x86_64__)
	register long r10 __asm__("r10") = d;
	register long r8 __asm__("r8") = e;
	register long r9 __asm__("r9") = f;
	__asm__ volatile("syscall"
			 : "=a"(ret)
			 : "a"(n), "D"(a), "S"(b), "d"(c), "r"(r10), "r"(r8), "r"(r9)
			 : "rcx", "r11", "memory");
#elif defined(__aarch64__)
	register long x8 __asm__("x8") = n;
	register long x0 __asm__("x0") = a;
	register long x1 __asm__("x1") = b;
	register long x2 __asm__("x2") = c;
	register long x3 __asm__("x3") = d;
	register long x4 __asm__("x4") = e;
	register long x5 __asm__("x5") = f;
	__asm__ volatile("svc 0" : "+r"(x0) : "r"(x8), "r"(x1), "r"(x2), "r"(x3), "r"(x4), "r"(x5) : "memory");
	ret = x0;
#else
#error "relicscanRawSyscall: x86_64 and aarch64 only"
#endif
	if ((unsigned long)ret > -4096UL) {
		errno = (int)-ret;
		return -1;
	}
	return ret;
}

/* Reads six arguments whatever the caller passed (as the kernel's entry does with registers):
 * the sixth may lie in the caller's frame, which ASan would take for an overflow. */
__attribute__((no_sanitize_address)) long syscall(long n, ...)
{
	va_list ap;
	va_start(ap, n);
	long a = va_arg(ap, long), b = va_arg(ap, long), c = va_arg(ap, long);
	long d = va_arg(ap, long), e = va_arg(ap, long), f = va_arg(ap, long);
	/* Arguments narrower than a long (an int fd, AT_FDCWD) arrive with undefined upper halves:
	 * compared as ints below. */
	va_end(ap);
	int ret;
	if (n == SYS_openat && (int)a == AT_FDCWD && relicscanFakeUvcOpen((const char *)b, &ret))
		return ret;
	if (n == SYS_ioctl && relicscanFakeUvcIoctl((int)a, (unsigned long)b, (void *)c, &ret))
		return ret;
	if (n == SYS_close && relicscanFakeUvcClose((int)a, &ret))
		return ret;
	return relicscanRawSyscall(n, a, b, c, d, e, f);
}

static mode_t modeArg(int flags, va_list ap)
{
	return (flags & (O_CREAT | __O_TMPFILE)) ? va_arg(ap, mode_t) : 0;
}

int open(const char *path, int flags, ...)
{
	va_list ap;
	va_start(ap, flags);
	const mode_t mode = modeArg(flags, ap);
	va_end(ap);
	int ret;
	if (relicscanFakeUvcOpen(path, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_openat, AT_FDCWD, (long)path, flags, mode, 0, 0);
}

int open64(const char *path, int flags, ...)
{
	va_list ap;
	va_start(ap, flags);
	const mode_t mode = modeArg(flags, ap);
	va_end(ap);
	int ret;
	if (relicscanFakeUvcOpen(path, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_openat, AT_FDCWD, (long)path, flags, mode, 0, 0);
}

int close(int fd)
{
	int ret;
	if (relicscanFakeUvcClose(fd, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_close, fd, 0, 0, 0, 0, 0);
}

int ioctl(int fd, unsigned long request, ...)
{
	va_list ap;
	va_start(ap, request);
	void *arg = va_arg(ap, void *);
	va_end(ap);
	int ret;
	if (relicscanFakeUvcIoctl(fd, request, arg, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_ioctl, fd, (long)request, (long)arg, 0, 0, 0);
}

int stat(const char *path, struct stat *st)
{
	int ret;
	if (relicscanFakeUvcStat(path, st, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_newfstatat, AT_FDCWD, (long)path, (long)st, 0, 0, 0);
}

int stat64(const char *path, struct stat64 *st)
{
	int ret;
	if (relicscanFakeUvcStat(path, st, &ret))
		return ret;
	return (int)relicscanRawSyscall(SYS_newfstatat, AT_FDCWD, (long)path, (long)st, 0, 0, 0);
}

char *realpath(const char *path, char *resolved)
{
	char *ret;
	if (relicscanFakeUvcRealpath(path, resolved, &ret))
		return ret;
	static char *(*real)(const char *, char *);
	if (!real)
		real = (char *(*)(const char *, char *))dlsym(RTLD_NEXT, "realpath");
	return real(path, resolved);
}

int lockf64(int fd, int cmd, off64_t len)
{
	int ret;
	if (relicscanFakeUvcLockf(fd, &ret))
		return ret;
	static int (*real)(int, int, off64_t);
	if (!real)
		real = (int (*)(int, int, off64_t))dlsym(RTLD_NEXT, "lockf64");
	return real(fd, cmd, len);
}

int lockf(int fd, int cmd, off_t len)
{
	return lockf64(fd, cmd, len);
}

int access(const char *path, int mode)
{
	struct stat st;
	int ret;
	if (relicscanFakeUvcStat(path, &st, &ret))
		return ret; // the nodes are rw for the test's user
	return (int)relicscanRawSyscall(SYS_faccessat, AT_FDCWD, (long)path, mode, 0, 0, 0);
}
