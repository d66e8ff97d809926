/* The example's clock on the emulated Cortex-M4: SysTick on the processor clock, extended past its
 * 24 bits by its interrupt. Under QEMU's -icount the virtual clock advances a fixed time per
 * instruction, so the ticks count instructions: m4_calibrate() times a loop of a known number of
 * instructions and now_us() returns *instructions* (not microseconds) since start-up. On a real
 * part the same SysTick counts CPU cycles. */
#include <stdint.h>

#define M4_SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define M4_SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define M4_SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#define M4_SYST_RELOAD 0xFFFFFFu

static volatile uint32_t m4_wraps = 0;
static double m4_instructions_per_tick = 1.0;

void SysTick_Handler(void) { ++m4_wraps; }

static uint64_t m4_ticks(void) {
  uint32_t w, v;
  do {  /* a wrap between the two reads is seen as a changed count: read again */
    w = m4_wraps;
    v = M4_SYST_CVR;
  } while (w != m4_wraps);
  return (uint64_t)w * (M4_SYST_RELOAD + 1u) + (M4_SYST_RELOAD - v);
}

static void m4_calibrate(void) {
  uint32_t n = 200000u;  /* "subs; bne": 2 instructions an iteration */
  uint64_t t0, t1;
  M4_SYST_RVR = M4_SYST_RELOAD;
  M4_SYST_CVR = 0;
  M4_SYST_CSR = 7;  /* processor clock, interrupt on wrap, enabled */
  while (M4_SYST_CVR == 0) {
  }  /* the first reload: from here each count down from the reload value is one period */
  t0 = m4_ticks();
  __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n));
  t1 = m4_ticks();
  m4_instructions_per_tick = 400000.0 / (double)(t1 - t0);
}

static double now_us(void) { return (double)m4_ticks() * m4_instructions_per_tick; }

unsigned long m4_stack_used(void); /* m4/startup.c: the stack's high-water mark in bytes */
