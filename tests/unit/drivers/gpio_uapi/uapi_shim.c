/*
 * The system calls libgpiod 1.6 makes, interposed in the test process: a call that concerns a
 * fake GPIO chip (its /dev path, its sysfs dev attribute, its fds) goes to the fake kernel in
 * fake_gpio_uapi.cpp; every other call goes on to libc. ppoll and read need no interposing: the
 * fake's event fds are pipes. The test executable exports these (ENABLE_EXPORTS), so they take
 * precedence over libc's for libgpiod.so too.
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stddef.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

/* The fake kernel's side (C++). Each returns 1 when the call was the fake's (*ret set), else 0. */
int relicscanFakeGpioOpen(const char *path, int flags, int *ret);
int relicscanFakeGpioClose(int fd, int *ret);
int relicscanFakeGpioIoctl(int fd, unsigned long request, void *arg, int *ret);
int relicscanFakeGpioStat(const char *path, struct stat *st, int *ret);
int relicscanFakeGpioAccess(const char *path, int *ret);
int relicscanFakeGpioScandir(const char *dir, struct dirent ***names, int (*filter)(const struct dirent *),
			     int (*compar)(const struct dirent **, const struct dirent **), int *ret);
void relicscanFakeGpioCountAlloc(void);
void relicscanFakeGpioNoteAlloc(void *p, size_t n, void *caller);

static void *next(const char *name)
{
	return dlsym(RTLD_NEXT, name);
}

int open(const char *path, int flags, ...)
{
	mode_t mode = 0;
	if (flags & (O_CREAT | __O_TMPFILE)) {
		va_list ap;
		va_start(ap, flags);
		mode = va_arg(ap, mode_t);
		va_end(ap);
	}
	int ret;
	if (relicscanFakeGpioOpen(path, flags, &ret))
		return ret;
	static int (*real)(const char *, int, ...);
	if (!real)
		real = (int (*)(const char *, int, ...))next("open");
	return real(path, flags, mode);
}

int close(int fd)
{
	int ret;
	if (relicscanFakeGpioClose(fd, &ret))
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
	if (relicscanFakeGpioIoctl(fd, request, arg, &ret))
		return ret;
	return (int)syscall(SYS_ioctl, fd, request, arg);
}

int stat(const char *path, struct stat *st)
{
	int ret;
	if (relicscanFakeGpioStat(path, st, &ret))
		return ret;
	static int (*real)(const char *, struct stat *);
	if (!real)
		real = (int (*)(const char *, struct stat *))next("stat");
	return real(path, st);
}

int lstat(const char *path, struct stat *st)
{
	int ret;
	if (relicscanFakeGpioStat(path, st, &ret))
		return ret;
	static int (*real)(const char *, struct stat *);
	if (!real)
		real = (int (*)(const char *, struct stat *))next("lstat");
	return real(path, st);
}

int access(const char *path, int mode)
{
	int ret;
	if (relicscanFakeGpioAccess(path, &ret))
		return ret;
	static int (*real)(const char *, int);
	if (!real)
		real = (int (*)(const char *, int))next("access");
	return real(path, mode);
}

int scandir(const char *dir, struct dirent ***names, int (*filter)(const struct dirent *),
	    int (*compar)(const struct dirent **, const struct dirent **))
{
	int ret;
	if (relicscanFakeGpioScandir(dir, names, filter, compar, &ret))
		return ret;
	static int (*real)(const char *, struct dirent ***, int (*)(const struct dirent *),
			   int (*)(const struct dirent **, const struct dirent **));
	if (!real)
		real = (int (*)(const char *, struct dirent ***, int (*)(const struct dirent *),
				int (*)(const struct dirent **, const struct dirent **)))next("scandir");
	return real(dir, names, filter, compar);
}

#ifdef RELICSCAN_NO_MALLOC_COUNT
int relicscanFakeGpioCountsAllocs(void)
{
	return 0;
}
#else
int relicscanFakeGpioCountsAllocs(void)
{
	return 1;
}

/* Allocations counted on the thread the test watches (glibc's own allocator underneath). */
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);

void *malloc(size_t n)
{
	relicscanFakeGpioCountAlloc();
	void *p = __libc_malloc(n);
	relicscanFakeGpioNoteAlloc(p, n, __builtin_return_address(0));
	return p;
}

void *calloc(size_t n, size_t size)
{
	relicscanFakeGpioCountAlloc();
	void *p = __libc_calloc(n, size);
	relicscanFakeGpioNoteAlloc(p, n * size, __builtin_return_address(0));
	return p;
}

void *realloc(void *p, size_t n)
{
	relicscanFakeGpioCountAlloc();
	return __libc_realloc(p, n);
}
#endif
