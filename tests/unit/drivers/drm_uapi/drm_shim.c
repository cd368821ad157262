/*
 * The system calls libdrm 2.4 and drm_device.cpp make, interposed in the test process (as
 * gpio_uapi/uapi_shim.c does for libgpiod): a call that concerns a fake DRM card (its
 * /dev/dri path, the /dev/dri listing, its fds, a mapping of its dumb buffers) goes to the fake
 * kernel in fake_drm_uapi.cpp; every other call goes on to the kernel. poll and read need no
 * interposing: a card's fd is a pipe the fake writes its events to. The test executable exports
 * these (ENABLE_EXPORTS), so they take precedence over libc's for libdrm.so and libstdc++.so too.
 * The fallbacks are the raw system calls: nothing here calls dlsym or allocates, so they are
 * safe before main and under the sanitizers (whose interceptors of these are bypassed).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stddef.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <unistd.h>

/* The fake kernel's side (C++). Each returns 1 when the call was the fake's (*ret set), else 0. */
int relicscanFakeDrmOpen(const char *path, int *ret);
int relicscanFakeDrmOpenDir(const char *path, int flags, int *ret);
int relicscanFakeDrmClose(int fd, int *ret);
int relicscanFakeDrmIoctl(int fd, unsigned long request, void *arg, int *ret);
int relicscanFakeDrmMmap(void *addr, size_t len, int prot, int flags, int fd, long offset, void **ret);
void relicscanFakeDrmMunmap(void *addr, size_t len);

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
	if (relicscanFakeDrmOpen(path, &ret))
		return ret;
	return (int)syscall(SYS_openat, AT_FDCWD, path, flags, mode);
}

int open64(const char *path, int flags, ...)
{
	va_list ap;
	va_start(ap, flags);
	const mode_t mode = modeArg(flags, ap);
	va_end(ap);
	int ret;
	if (relicscanFakeDrmOpen(path, &ret))
		return ret;
	return (int)syscall(SYS_openat, AT_FDCWD, path, flags, mode);
}

/* std::filesystem::directory_iterator opens the directory with openat, then fdopendir. */
int openat(int dirfd, const char *path, int flags, ...)
{
	va_list ap;
	va_start(ap, flags);
	const mode_t mode = modeArg(flags, ap);
	va_end(ap);
	int ret;
	if (dirfd == AT_FDCWD && relicscanFakeDrmOpenDir(path, flags, &ret))
		return ret;
	if (dirfd == AT_FDCWD && relicscanFakeDrmOpen(path, &ret))
		return ret;
	return (int)syscall(SYS_openat, dirfd, path, flags, mode);
}

int close(int fd)
{
	int ret;
	if (relicscanFakeDrmClose(fd, &ret))
		return ret;
	return (int)syscall(SYS_close, fd);
}

int ioctl(int fd, unsigned long request, ...)
{
	va_list ap;
	va_start(ap, request);
	void *arg = va_arg(ap, void *);
	va_end(ap);
	int ret;
	if (relicscanFakeDrmIoctl(fd, request, arg, &ret))
		return ret;
	return (int)syscall(SYS_ioctl, fd, request, arg);
}

void *mmap(void *addr, size_t len, int prot, int flags, int fd, off_t offset)
{
	void *ret;
	if (fd >= 0 && relicscanFakeDrmMmap(addr, len, prot, flags, fd, (long)offset, &ret))
		return ret;
	return (void *)syscall(SYS_mmap, addr, len, prot, flags, fd, offset);
}

void *mmap64(void *addr, size_t len, int prot, int flags, int fd, off_t offset)
{
	return mmap(addr, len, prot, flags, fd, offset);
}

int munmap(void *addr, size_t len)
{
	relicscanFakeDrmMunmap(addr, len);
	return (int)syscall(SYS_munmap, addr, len);
}
